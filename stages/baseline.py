"""bc / bco / gail: fit one baseline for every split of a task (python -m stages.baseline --task T --method M).

Reads the demos and the segment stage's bounds and splits (each method fits on each split's
train demos only), writes ``artifacts/<task>/<method>/<method>.pt`` and ``metrics/<task>/<method>.json``,
and logs the training history to MLflow like the NODE-IL stages do.
"""

import argparse

from nodeil.io import write_json
from nodeil.stage import begin, log_history, plot_history, training_data
from nodeil.tasks import get_task
from nodeil.tracking import start_run

METHODS = ("bc", "bco", "gail")  # their params keys: dvc.yaml (nodeil.stage.declared_params)
TITLES = {"bc": "BC", "bco": "BCO", "gail": "GAIL (train: discriminator loss, val: action MSE)"}


def main() -> None:
    ap = argparse.ArgumentParser(add_help=False)
    ap.add_argument("--method", required=True, choices=METHODS)
    args, rest = ap.parse_known_args()
    ctx = begin(args.method, rest)
    import torch

    # one thread whatever base.torch_threads says: these MLPs are tiny, and with 2 threads on a
    # shared 2-core machine one BC iteration took 338 ms instead of 7 ms (measured)
    torch.set_num_threads(1)
    p, task, method = ctx.params, get_task(ctx.task_name), args.method
    demos, bounds, splits = training_data(ctx, task)
    out = ctx.art(method)
    ckpt = out / f"{method}.pt"
    seg = (p.segment.gripper_settle_tol, p.segment.distance_threshold)
    with start_run(ctx.task_name, method, ctx.flat, ctx.hash) as run:
        if method == "bc":
            from nodeil.methods.bc import fit_bc

            hist, metrics = fit_bc(task, demos, bounds, splits, p.bc, p.base.seed, ckpt)
        elif method == "bco":
            from nodeil.methods.bco import fit_bco

            hist, metrics = fit_bco(task, demos, bounds, splits, p.bco, p.base.seed, ckpt, *seg)
        else:
            from nodeil.methods.gail import fit_gail

            hist, metrics = fit_gail(task, demos, bounds, splits, p.gail, p.base.seed, ckpt, *seg)
        log_history(run, method, hist)
        run.log_metrics(metrics)
        plot_history(out / "loss.png", f"{TITLES[method]} — {task.name}", hist)
        write_json(ctx.metrics_path(method), metrics)
        run.log_artifact(out / "loss.png")
    ctx.done([ckpt, ctx.metrics_path(method)])


if __name__ == "__main__":
    main()
