"""GAIL generator steps per second at gail.workers 1 and 2, side by side in one run.

    python benchmarks/bench_gail_workers.py [--task excavating] [--steps 512] [--splits 2]

Fits ``--splits`` splits of one task's committed-size demos (collected here by the task's
feedback expert, so nothing needs a prior ``dvc repro``) with the default profile's GAIL config
at ``--steps`` generator steps per split, first one split after the other in this process, then
the splits side by side on that many worker processes, and prints env steps per second of each
and their ratio. Both fits must give byte-identical checkpoints (checked): workers schedule, they
do not change the result. Quote the ratio, not the seconds: these machines are shared.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="excavating")
    ap.add_argument("--steps", type=int, default=512, help="generator steps per split")
    ap.add_argument("--splits", type=int, default=2)
    ap.add_argument("--demos", type=int, default=4)
    args = ap.parse_args()

    import torch

    from nodeil.data.demos import Demo
    from nodeil.data.segment import segment_demo
    from nodeil.experts.collect import collect
    from nodeil.methods.gail import fit_gail
    from nodeil.registries import load_params
    from nodeil.tasks import get_task

    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    p = load_params("params.yaml")
    task = get_task(args.task)
    eps, _ = collect(task, "feedback", args.demos, 2 * args.demos, p.demos.max_episode_steps, seed_base=70_000)
    demos = [Demo(seed=e.seed, states=e.states, actions=e.actions) for e in eps]
    bounds = [segment_demo(task, d.states, d.actions, p.segment.gripper_settle_tol, p.segment.distance_threshold)
              for d in demos]
    half = len(demos) // 2
    splits = [{"split": k, "train": list(range(len(demos)))[k % 2 * half:][:half] or [0], "val": [], "test": []}
              for k in range(args.splits)]
    rounds = max(1, args.steps // p.gail.gen_train_timesteps)
    rates = {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, args.splits):
            cfg = dataclasses.replace(p.gail, total_timesteps=rounds * p.gail.gen_train_timesteps, workers=workers)
            t0 = time.perf_counter()
            _, m = fit_gail(task, demos, bounds, splits, cfg, 0, Path(tmp) / f"w{workers}" / "gail.pt",
                            p.segment.gripper_settle_tol, p.segment.distance_threshold)
            rates[workers] = m["env_steps_per_second"]
            print(f"gail.workers={workers}: {m['env_steps_per_split'] * len(splits):.0f} generator steps in "
                  f"{time.perf_counter() - t0:.1f} s, {rates[workers]:.1f} env steps/s")
        same = (Path(tmp) / "w1" / "gail.pt").read_bytes() == (Path(tmp) / f"w{args.splits}" / "gail.pt").read_bytes()
    print(f"{args.task}: workers {args.splits} / workers 1 = {rates[args.splits] / rates[1]:.2f}x env steps/s; "
          f"checkpoints byte-identical: {same}")
    if not same:
        raise SystemExit("the checkpoints differ: gail.workers changed the result")


if __name__ == "__main__":
    main()
