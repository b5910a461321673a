"""gp_il: fit GP-IL (GP dynamics + Control-NODE through it) and the Table IV comparison with Dynamic-NODE."""

from nodeil.io import write_json
from nodeil.methods import get_method, task_budgets
from nodeil.methods.gp_il import CONTROL_FILE, GP_FILE, fit_gp_il, table4
from nodeil.stage import begin, log_history, plot_history, training_data
from nodeil.tasks import get_task
from nodeil.tracking import start_run


def main() -> None:
    ctx = begin("gp_il")
    task = get_task(ctx.task_name)
    p = task_budgets(ctx.params, task.name)  # the task's GP-IL budget (budgets.factor_per_task)
    demos, bounds, splits = training_data(ctx, task)
    out = get_method("gp_il").artifact_paths(ctx.task_artifacts)["gp_il"]  # artifacts/<task>/methods/gp_il/
    t4_path = ctx.metrics_path("table4")
    with start_run(ctx.task_name, "gp_il", ctx.flat, ctx.hash, method="gp_il") as run:
        gp_hist, chist, metrics = fit_gp_il(task, demos, bounds, splits, p.gp_il, p.control, p.base.seed, out,
                                            resume_ckpt=ctx.task_artifacts / ".gp_il.resume.pt")
        its = [h[0] for h in gp_hist]
        run.log_curve("gp_neg_mll", its, [h[1] for h in gp_hist])
        run.log_curve("gp_val_one_step_mse", its, [h[2] for h in gp_hist])
        log_history(run, "gp_il_control", chist)
        t4 = table4(task, demos, bounds, splits, ctx.art("dynamics") / "dynamic_node.pt", out / GP_FILE, p.gp_il,
                    p.base.seed, ctx.task_artifacts, metrics["gp_train_seconds"])
        run.log_metrics(metrics)
        run.log_metrics({f"table4.{k}": v for k, v in t4.items() if isinstance(v, (int, float))})
        plot_history(out / "loss.png", f"GP-IL Control-NODE — {task.name}", chist)
        write_json(ctx.metrics_path("gp_il"), metrics)
        write_json(t4_path, t4)
        run.log_artifact(out / "loss.png")
        run.log_artifact(t4_path)
    ctx.done([out / GP_FILE, out / CONTROL_FILE, ctx.metrics_path("gp_il"), t4_path])


if __name__ == "__main__":
    main()
