"""What the ladder's solver_paper rung (both NODEs solved with dopri5 + adjoint) would cost, measured.

    dvc repro segment@<task>         # the task's demos and splits in artifacts/ (about 2 min)
    python benchmarks/bench_solver_rung.py [--task excavating] [--splits 3] [--dynamics-its 10] [--control-its 4]

Fits the task's Dynamic-NODE and Control-NODE ensembles on the ladder's splits (the first ``--splits``
of artifacts/<task>/segment/splits.json; the reproduction profile's ladder runs 3) exactly as the ladder
stage's ``fit_rung`` does, with the default's solver, with the rung's, and with the rung's dopri5 but
direct backprop instead of the adjoint (the adjoint's share of the cost), each for a few iterations,
side by side in one process on one thread (a ladder fit is one single-threaded pool job), and prints
the seconds per iteration of each, their ratios, and the fit time projected to the params' iterations.
Quote the ratio: these machines are shared. The projection is rough in one direction: dopri5 picks
its steps from the model, and a trained model needs more of them than a fresh one
(benchmarks/bench_node.py: 226 function evaluations per Dynamic-NODE step after training).
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="excavating")
    ap.add_argument("--splits", type=int, default=3, help="the ladder's splits (reproduction profile: 3)")
    ap.add_argument("--dynamics-its", type=int, default=10)
    ap.add_argument("--control-its", type=int, default=4)
    args = ap.parse_args()

    import torch

    from nodeil.data.demos import load_demos
    from nodeil.experiments.ladder import RUNGS, _replaced, control_config
    from nodeil.methods.node_il import fit_control, fit_dynamics
    from nodeil.pipeline.io import read_json
    from nodeil.registries import load_checked
    from nodeil.tasks import get_task

    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    p = load_checked("params.yaml")
    task = get_task(args.task)
    art = Path("artifacts") / args.task
    if not (art / "segment" / "splits.json").is_file():
        raise SystemExit(f"{art}/segment/splits.json is missing: run `dvc repro segment@{args.task}` first")
    demos = load_demos(art / "demos", task)
    seg = read_json(art / "segment" / "segments.json", "segments")
    bounds = [[tuple(b) for b in bb] for bb in seg["bounds"]]
    splits = read_json(art / "segment" / "splits.json", "splits")[: args.splits]
    rung = RUNGS["solver_paper"].on(task)
    base = RUNGS["without_dynamics"].on(task)  # any rung that leaves the solver: its configs are the default's
    full_dyn, full_ctl = p.dynamics.optim.iterations, control_config(p.control, task.name, base).optim.iterations

    def shortened(cfg, its):  # the same model and batch, ``its`` iterations, one validation pass at the end
        return dataclasses.replace(cfg, optim=dataclasses.replace(cfg.optim, iterations=its, val_every=its))

    # the paper's solver with direct backprop instead of the adjoint (the solver_dopri5 rung): the adjoint's
    # share of the cost (its gradients equal direct backprop's within 0.2 %: benchmarks/bench_node.py)
    direct_rung = RUNGS["solver_dopri5"].on(task)
    settings = [("default (midpoint x1, direct)", p.dynamics, control_config(p.control, task.name, base)),
                ("solver_dopri5 (dopri5, direct)", _replaced(p.dynamics, direct_rung.dynamics),
                 control_config(p.control, task.name, direct_rung)),
                ("solver_paper (dopri5 + adjoint)", _replaced(p.dynamics, rung.dynamics),
                 control_config(p.control, task.name, rung))]
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, dyn_cfg, ctl_cfg in settings:
            out = Path(tmp) / name.split()[0].strip(",")
            out.mkdir()
            _, dm = fit_dynamics(task, demos, bounds, splits, shortened(dyn_cfg, args.dynamics_its),
                                 ctl_cfg.action_frame == "relative", p.base.seed, out / "dynamic_node.pt")
            _, cm = fit_control(task, demos, bounds, splits, shortened(ctl_cfg, args.control_its),
                                out / "dynamic_node.pt", p.base.seed, out / "control_node.pt")
            rows[name] = (dm["train_seconds"] / args.dynamics_its, cm["train_seconds"] / args.control_its)
            print(f"[bench] {name}: {rows[name][0]:.3f} s / Dynamic-NODE iteration, {rows[name][1]:.3f} s / "
                  f"Control-NODE iteration", flush=True)

    (d0, c0), (dd, cd), (d1, c1) = rows.values()
    members = args.splits * len(task.skills)
    print(f"\n{args.task}: {args.splits} splits x {len(task.skills)} skills = {members} members per ensemble, "
          f"{full_dyn} Dynamic-NODE and {full_ctl} Control-NODE iterations (params.yaml)")
    print(f"{'':34s} {'dyn s/it':>9s} {'ctl s/it':>9s} {'fit h (projected)':>18s}")
    for name, (d, c) in rows.items():
        print(f"{name:34s} {d:9.3f} {c:9.3f} {(d * full_dyn + c * full_ctl) / 3600:18.2f}")
    print(f"ratio solver_paper / default: Dynamic-NODE {d1 / d0:.0f}x, Control-NODE {c1 / c0:.0f}x per iteration; "
          f"dopri5 direct / default: {dd / d0:.1f}x, {cd / c0:.1f}x")


if __name__ == "__main__":
    main()
