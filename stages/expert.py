"""expert: prepare and measure the task's expert (SB3 RL training, or the motion planner)."""

from nodeil.experts.measure import prepare_expert
from nodeil.io import write_json
from nodeil.stage import begin
from nodeil.tasks import get_task
from nodeil.tracking import start_run


def main() -> None:
    ctx = begin("expert")
    task = get_task(ctx.task_name)
    out = ctx.art("expert")
    with start_run(ctx.task_name, "expert", ctx.flat, ctx.hash) as run:
        summary, curve = prepare_expert(task, ctx.params, out)
        run.log_metrics({k: v for k, v in summary.items() if isinstance(v, (int, float))})
        if curve:
            run.log_curve("rl_episode_return", curve["steps"], curve["returns"])
        write_json(out / "expert.json", summary)
        write_json(ctx.metrics_path("expert"), summary)
        run.log_artifact(out / "expert.json")
    ctx.done([out / "expert.json", ctx.metrics_path("expert")])


if __name__ == "__main__":  # spawned evaluation workers re-import this module
    main()
