"""fit: one fit step of one method for every split of a task (python -m stages.fit --task T --step S).

The steps are the method records' (``nodeil.methods``, ``Method.fit_steps``): a method without steps
of its own is one step under its name, run by dvc.yaml's task x method matrix
(``baseline@<task>-<method>``, over ``baseline.methods``); a record that lists steps gets a per-task
stage for each, named as the step (NODE-IL's ``dynamics`` then ``control``, GP-IL's ``gp_il``).
Reads the demos and the segment stage's bounds and splits (each fit sees each split's train demos
only), gives the step the params keys its record declares and nothing else (with the task's
``budgets.factor_per_task``, and the task with ``inputs.goal`` where it reads ``inputs``), writes its
files under ``artifacts/<task>/<step.out>/``, ``metrics/<task>/<step>.json`` and the step's other
tables, and logs the history to MLflow (run ``<task>__<step>``). With ``NODEIL_SCHEDULER`` set the fit
itself is one job on that Dask cluster (``nodeil.pipeline.stage.run_fit``). Nothing here names a method.
"""

import argparse

from nodeil.methods import fit_step
from nodeil.pipeline.io import write_json
from nodeil.pipeline.stage import begin, log_history, plot_history, run_fit
from nodeil.pipeline.tracking import start_run
from nodeil.tasks import get_task


def main() -> None:
    ap = argparse.ArgumentParser(add_help=False)
    ap.add_argument("--step", required=True, help="a fit step (a method's name for the matrix stage)")
    args, rest = ap.parse_known_args()
    method, step = fit_step(args.step)
    # the matrix stage's instance is named after its method (${item.method} in its params)
    ctx = begin("baseline", rest, method=method.name) if step.matrix else begin(step.name, rest)
    import torch

    if step.threads is not None:
        torch.set_num_threads(step.threads)
    task = get_task(ctx.task_name)
    out = ctx.task_artifacts / step.out
    with start_run(ctx.task_name, step.name, ctx.flat, ctx.hash, extra_tags={"method": method.name},
                   script="fit") as run:
        fit = run_fit(ctx, step)  # here, or one job on the cluster with NODEIL_SCHEDULER set
        for name, (xs, ys) in fit.curves.items():
            run.log_curve(name, xs, ys)
        log_history(run, step.curve or step.name, fit.history)
        run.log_metrics(fit.metrics)
        for name, table in fit.tables.items():
            run.log_metrics({f"{name}.{k}": v for k, v in table.items() if isinstance(v, (int, float))})
        plot_history(out / "loss.png", f"{step.title} — {task.name}", fit.history)
        write_json(ctx.metrics_path(step.name), fit.metrics)
        for name, table in fit.tables.items():
            write_json(ctx.metrics_path(name), table)
        run.log_artifact(out / "loss.png")
        for name in fit.tables:
            run.log_artifact(ctx.metrics_path(name))
    ctx.done([*fit.artifacts.values(), ctx.metrics_path(step.name), *map(ctx.metrics_path, fit.tables)])


if __name__ == "__main__":
    main()
