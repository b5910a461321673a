"""skill_eval: each skill of the studied method (NODE-IL: ``nodeil.methods.studied``) from the expert's own
state at its boundary (split 0's test episodes)."""

from nodeil.evaluate.rollout import RolloutOptions
from nodeil.evaluate.skill_eval import evaluate_skills, skill_success
from nodeil.methods import artifact_map, load_policy, studied
from nodeil.pipeline.io import write_json
from nodeil.pipeline.stage import begin, training_data
from nodeil.pipeline.tracking import start_run
from nodeil.tasks import get_task


def main() -> None:
    ctx = begin("skill_eval")
    p, task = ctx.params, get_task(ctx.task_name)
    demos, _, splits = training_data(ctx, task)
    seeds = [demos[i].seed for i in splits[0]["test"]][: p.evaluate.episodes_per_split or None]
    opts = RolloutOptions.from_params(p, demos)
    summary: dict = {"split": 0, "skills": list(task.skills)}
    for method in [studied().name]:  # the method under study; a baseline is one entry away (and minutes per task)
        policy = load_policy(method, artifact_map(ctx.task_artifacts, [method]), task, 0)
        summary[method] = skill_success(evaluate_skills(task, policy, seeds, opts), len(task.skills))
        with start_run(task.name, "skill_eval", ctx.flat, ctx.hash, method=method, split=0) as run:
            run.log_metrics(summary[method])
    write_json(ctx.metrics_path("skill_eval"), summary)
    ctx.done([ctx.metrics_path("skill_eval")])


if __name__ == "__main__":
    main()
