"""dynamics: fit the Dynamic-NODE of every (split, skill) as one ensemble."""

from nodeil.io import write_json
from nodeil.methods.node_il import fit_dynamics
from nodeil.stage import begin, log_history, plot_history, training_data
from nodeil.tasks import get_task
from nodeil.tracking import start_run


def main() -> None:
    ctx = begin("dynamics")
    p, task = ctx.params, get_task(ctx.task_name)
    demos, bounds, splits = training_data(ctx, task)
    out = ctx.art("dynamics")
    with start_run(ctx.task_name, "dynamics", ctx.flat, ctx.hash) as run:
        hist, metrics = fit_dynamics(task, demos, bounds, splits, p.dynamics, p.control.action_frame == "relative",
                                     p.base.seed, out / "dynamic_node.pt",
                                     resume_ckpt=out.parent / ".dynamics.resume.pt")
        log_history(run, "dynamics", hist)
        run.log_metrics(metrics)
        plot_history(out / "loss.png", f"Dynamic-NODE — {task.name}", hist)
        write_json(ctx.metrics_path("dynamics"), metrics)
        run.log_artifact(out / "loss.png")
        run.log_artifact(ctx.metrics_path("dynamics"))
    ctx.done([out / "dynamic_node.pt", ctx.metrics_path("dynamics")])


if __name__ == "__main__":
    main()
