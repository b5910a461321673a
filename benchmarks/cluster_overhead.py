"""A Dask cluster against the process pool: the same batch of real jobs on each, side by side.

    python benchmarks/cluster_overhead.py [--task peg_insertion] [--episodes 16] [--jobs 4] [--steps 600]
    python benchmarks/cluster_overhead.py --quick      (a minute: checks that it runs, numbers mean little)

The batch: ``--episodes`` feedback-expert episodes of ``--task`` (the demos stage's job,
nodeil.experts.collect.feedback_episodes, with the default profile's action noise; seeds from
90_000, far from every stage's) cut into ``--jobs`` jobs, on 2 workers of one torch thread each:

1. ``JobPool(2)``, the process pool a stage opens: its spawn and imports included, as every stage pays them;
2. ``NODEIL_SCHEDULER`` on a fresh 2-worker Dask cluster on 127.0.0.1 (LocalCluster, --nthreads 1):
   cold, the workers importing torch and ManiSkill on their first job (once per cluster, not per stage);
3. the same cluster again, warm: what every stage after the first sees;

then ``--noops`` jobs that do nothing, on a started process pool and on the warm cluster: the round
trip a job costs. Every way must return the same episodes, byte for byte (checked). Quote the
ratios, not the seconds: these machines are shared.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pickle
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from nodeil.pipeline.cluster import SCHEDULER_ENV  # noqa: E402
from nodeil.pipeline.pool import JobPool  # noqa: E402

SEED_BASE = 90_000


def batch(task: str, seeds: list[int], jobs: int, steps: int, noise: float) -> tuple[list, float]:
    """(the episodes, wall seconds) of ``seeds`` cut into ``jobs`` jobs on a fresh JobPool(2)."""
    from nodeil.experts.collect import feedback_episodes

    t0 = time.perf_counter()
    with JobPool(2) as pool:
        futures = [pool.submit(feedback_episodes, task, seeds[k::jobs], steps, noise, 0) for k in range(jobs)]
        episodes = [ep for f in futures for ep in f.result()]
    return episodes, time.perf_counter() - t0


def fingerprint(episodes: list) -> list[bytes]:
    """Each episode field's pickle: bytes of every value (one pickle of the whole list would also
    compare which equal dict keys happen to be one string object after the transport)."""
    return [pickle.dumps(getattr(e, f.name)) for e in episodes for f in dataclasses.fields(e)]


def noop_seconds(n: int) -> float:
    """Per-job round trip: ``n`` jobs that do nothing on a JobPool(2) already started (one warm-up job each)."""
    with JobPool(2) as pool:
        for f in [pool.submit(os.getpid) for _ in range(4)]:
            f.result()
        t0 = time.perf_counter()
        for f in [pool.submit(os.getpid) for _ in range(n)]:
            f.result()
        return (time.perf_counter() - t0) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="peg_insertion")
    ap.add_argument("--episodes", type=int, default=16)
    ap.add_argument("--jobs", type=int, default=4,
                    help="jobs the episodes are cut into (the demos stage: 8 seeds a job)")
    ap.add_argument("--steps", type=int, default=600, help="episode step limit (demos.max_episode_steps)")
    ap.add_argument("--noops", type=int, default=200)
    ap.add_argument("--quick", action="store_true", help="4 episodes of 40 steps in 2 jobs, 20 no-op jobs")
    args = ap.parse_args()
    if args.quick:
        args.episodes, args.jobs, args.steps, args.noops = 4, 2, 40, 20

    from distributed import LocalCluster

    from nodeil.registries import load_params

    noise = load_params(Path(__file__).resolve().parents[1] / "profiles" / "default.yaml").demos.action_noise
    seeds = [SEED_BASE + i for i in range(args.episodes)]
    os.environ.pop(SCHEDULER_ENV, None)
    print(f"{args.task}: {args.episodes} feedback-expert episodes (<= {args.steps} steps) in {args.jobs} jobs, "
          "2 workers",
          flush=True)
    local, t_pool = batch(args.task, seeds, args.jobs, args.steps, noise)
    print(f"  process pool (spawn + imports + batch)  {t_pool:7.1f} s", flush=True)
    pool_noop = noop_seconds(args.noops)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None,
                      worker_dashboard_address=None) as cluster:
        os.environ[SCHEDULER_ENV] = cluster.scheduler_address
        try:
            cold, t_cold = batch(args.task, seeds, args.jobs, args.steps, noise)
            print(f"  dask cluster, cold (workers import)     {t_cold:7.1f} s", flush=True)
            warm, t_warm = batch(args.task, seeds, args.jobs, args.steps, noise)
            print(f"  dask cluster, warm                      {t_warm:7.1f} s", flush=True)
            dask_noop = noop_seconds(args.noops)
        finally:
            os.environ.pop(SCHEDULER_ENV, None)
    same = fingerprint(local) == fingerprint(cold) == fingerprint(warm)
    print(f"  a no-op job's round trip: process pool {pool_noop * 1e3:.2f} ms, dask {dask_noop * 1e3:.2f} ms "
          f"({dask_noop / pool_noop:.1f}x)")
    print(f"{args.task}: dask cold / process pool = {t_cold / t_pool:.2f}x, dask warm / process pool = "
          f"{t_warm / t_pool:.2f}x wall; episodes byte-identical: {same}")
    if not same:
        raise SystemExit("the episodes differ between the process pool and the cluster")


if __name__ == "__main__":
    main()
