"""The paper profile's NODE fits on N cluster workers: projected wall time from measured iteration times.

    python benchmarks/cluster_projection.py [--workers 1 2 5 10 25] [--ctl-s 20.606] [--dyn-s 3.2513]

On a cluster (docs/cluster.md) each fit step of a task is one job (``nodeil.pipeline.stage.run_fit``):
its splits and skills are members of one batched ensemble and train together, so a task's
Dynamic-NODE fit, then its Control-NODE fit, run one after the other on one worker, and the tasks'
chains run side by side. The makespan on N one-thread workers is the longest-processing-time-first
schedule of the five chains. The NODE fits are nearly all of the paper profile's compute (10 000
iterations of dopri5 + adjoint each); the rollouts and the baselines' fits are left out.

Inputs, all measured, none assumed: a member-iteration costs 1/3 of a 3-member ensemble iteration
(``--dyn-s``, ``--ctl-s``: benchmarks/bench_node.py sections 1 and 2, paper setting, one torch thread,
2026-12-17 on this machine: 3.2513 s and 20.606 s; the Dynamic-NODE figure is for 8-step rollouts, the
paper profile trains one-step, so its share is an upper bound), the members per task (5 splits x the
task's skills), and the paper profile's iterations. Linear in members is what section 6 of
bench_node.py assumed too; section 3b measured a batched ensemble 2.4-2.7x faster than separate models,
so the figures are upper bounds.

Also printed: the same chains if each (split, fit) were a job of its own, which the code does not do
(a split is an ensemble member: docs/cluster.md says why), to show what that would buy.
"""

from __future__ import annotations

import argparse
import heapq
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def makespan(jobs: list[float], workers: int) -> float:
    """Longest-processing-time-first on ``workers`` identical workers: the finish time of the last job."""
    loads = [0.0] * workers
    heapq.heapify(loads)
    for j in sorted(jobs, reverse=True):
        heapq.heappush(loads, heapq.heappop(loads) + j)
    return max(loads)


def main() -> None:
    import tempfile

    from nodeil.pipeline.profile import merged
    from nodeil.registries import load_checked
    from nodeil.tasks import get_task, task_names

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2, 5, 10, 25])
    ap.add_argument("--dyn-s", type=float, default=3.2513, help="Dynamic-NODE s per 3-member iteration (paper setting)")
    ap.add_argument("--ctl-s", type=float, default=20.606, help="Control-NODE s per 3-member iteration (paper setting)")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "params.yaml").write_text(merged("paper", Path(__file__).resolve().parents[1]))
        p = load_checked(Path(tmp) / "params.yaml")
    splits = p.base.n_splits
    dyn_its, ctl_its = p.dynamics.optim.iterations, p.control.optim.iterations
    print(f"paper profile: {splits} splits, Dynamic-NODE {dyn_its} and Control-NODE {ctl_its} iterations, "
          f"Control-NODE solver {p.control.solver.method} (adjoint {p.control.solver.adjoint});\nper member-iteration: "
          f"dynamics {args.dyn_s / 3:.3f} s, control {args.ctl_s / 3:.3f} s")
    chains, per_split = {}, []
    for name in task_names():
        members = splits * len(get_task(name).skills)
        dyn, ctl = members * dyn_its * args.dyn_s / 3, members * ctl_its * args.ctl_s / 3
        chains[name] = dyn + ctl
        per_split += [(dyn + ctl) / splits] * splits
        print(f"  {name:16s} {members:3d} members: one job chain of {chains[name] / 3600:7.1f} h "
              f"(Dynamic-NODE {dyn / 3600:6.1f} h, Control-NODE {ctl / 3600:6.1f} h)")
    total = sum(chains.values())
    print(f"\n{'workers':>8s} {'fit steps as jobs (today)':>26s} {'(split, fit) as jobs (not done)':>32s}")
    for n in args.workers:
        print(f"{n:8d} {makespan(list(chains.values()), n) / 3600:22.1f} h {makespan(per_split, n) / 3600:28.1f} h")
    print(f"(one worker: {total / 3600:.0f} h = {total / 86400:.0f} days; past {len(chains)} workers the longest "
          f"task's chain bounds the fit-steps-as-jobs column)")


if __name__ == "__main__":
    main()
