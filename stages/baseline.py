"""baseline: fit one method for every split of a task (python -m stages.baseline --task T --method M).

One instance per (task, method) of ``baseline.methods`` (dvc.yaml's matrix, ``baseline@<task>-<method>``):
reads the demos and the segment stage's bounds and splits (each method fits on each split's train
demos only), fits through the method registry (``nodeil.methods.fit_method``) into
``artifacts/<task>/methods/<method>/``, writes ``metrics/<task>/<method>.json``, and logs the
training history to MLflow like the NODE-IL stages do. Nothing here names a method.
"""

import argparse

from nodeil.io import write_json
from nodeil.methods import get_method
from nodeil.registries import baseline_stage_methods
from nodeil.stage import begin, log_history, plot_history, training_data
from nodeil.tasks import get_task
from nodeil.tracking import start_run


def main() -> None:
    ap = argparse.ArgumentParser(add_help=False)
    ap.add_argument("--method", required=True, choices=baseline_stage_methods())
    args, rest = ap.parse_known_args()
    ctx = begin("baseline", rest, method=args.method)
    import torch

    from nodeil.methods import fit_method

    # one thread whatever base.torch_threads says: these MLPs are tiny, and with 2 threads on a
    # shared 2-core machine one BC iteration took 338 ms instead of 7 ms (measured)
    torch.set_num_threads(1)
    p, task, method = ctx.params, get_task(ctx.task_name), get_method(args.method)
    demos, bounds, splits = training_data(ctx, task)
    out = method.artifact_paths(ctx.task_artifacts)[method.name]  # artifacts/<task>/methods/<method>/
    with start_run(ctx.task_name, method.name, ctx.flat, ctx.hash) as run:
        fit = fit_method(method.name, task, demos, bounds, splits, p, p.base.seed, out)
        log_history(run, method.name, fit.history)
        run.log_metrics(fit.metrics)
        title = method.label + (f" ({method.history_title})" if method.history_title else "")
        plot_history(out / "loss.png", f"{title} — {task.name}", fit.history)
        write_json(ctx.metrics_path(method.name), fit.metrics)
        run.log_artifact(out / "loss.png")
    ctx.done([out, ctx.metrics_path(method.name)])


if __name__ == "__main__":
    main()
