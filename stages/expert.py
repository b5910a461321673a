"""expert: prepare and measure the task's expert (SB3 RL training, or the motion planner)."""

from nodeil.experts.measure import prepare_expert
from nodeil.pipeline.io import write_json
from nodeil.pipeline.stage import begin
from nodeil.pipeline.tracking import start_run
from nodeil.tasks import get_task

#: the summary entries that are the same on every rerun (the timings go to metrics/ only)
DETERMINISTIC = ("source", "success_rate", "check_episodes")


def main() -> None:
    ctx = begin("expert")
    task = get_task(ctx.task_name)
    out = ctx.art("expert")
    with start_run(ctx.task_name, "expert", ctx.flat, ctx.hash) as run:
        summary, curve = prepare_expert(task, ctx.params, out)
        run.log_metrics({k: v for k, v in summary.items() if isinstance(v, (int, float))})
        if curve:
            run.log_curve("rl_episode_return", curve["steps"], curve["returns"])
        # the tracked output holds only what the next stage may depend on: with the timings in it,
        # its hash changed on every run and the demos stage always reran after this one
        write_json(out / "expert.json", {k: v for k, v in summary.items() if k in DETERMINISTIC})
        write_json(ctx.metrics_path("expert"), summary)
        run.log_artifact(out / "expert.json")
    ctx.done([out / "expert.json", ctx.metrics_path("expert")])


if __name__ == "__main__":
    main()
