"""control: fit the Control-NODE of every (split, skill) through its frozen Dynamic-NODE."""

from nodeil.io import write_json
from nodeil.methods.node_il import fit_control
from nodeil.stage import begin, log_history, plot_history, training_data
from nodeil.tasks import get_task
from nodeil.tracking import start_run


def main() -> None:
    ctx = begin("control")
    p, task = ctx.params, get_task(ctx.task_name)
    demos, bounds, splits = training_data(ctx, task)
    out = ctx.art("control")
    with start_run(ctx.task_name, "control", ctx.flat, ctx.hash) as run:
        hist, metrics = fit_control(task, demos, bounds, splits, p.control, ctx.art("dynamics") / "dynamic_node.pt",
                                    p.base.seed, out / "control_node.pt", resume_ckpt=out.parent / ".control.resume.pt")
        log_history(run, "control", hist)
        run.log_metrics(metrics)
        plot_history(out / "loss.png", f"Control-NODE — {task.name}", hist)
        write_json(ctx.metrics_path("control"), metrics)
        run.log_artifact(out / "loss.png")
    ctx.done([out / "control_node.pt", ctx.metrics_path("control")])


if __name__ == "__main__":
    main()
