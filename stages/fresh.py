"""fresh: Table II beyond the 100 demo seeds — each split's policy on fresh initial states.

The seeds come from a range of their own (nodeil.evaluate.seeds.FRESH_SEED_BASE), kept where the
task's expert succeeds (as the demos are), so they are in no split and no demo and are neither the
validate nor the curves stage's seeds; split k gets seeds of its own (``fresh.episodes_per_split``).
Nothing chooses anything on them: the report shows them beside Table II. Writes
``metrics/<task>/fresh.json`` (the evaluate stage's summary per method, and the seeds) and
``fresh_episodes.csv``.
"""

from nodeil.evaluate.rollout import RolloutOptions
from nodeil.evaluate.run import finish_rollouts, record_rollouts, submit_evaluation
from nodeil.evaluate.seeds import FRESH_SEED_BASE, solved_seeds
from nodeil.methods import artifact_map, load_policy
from nodeil.pipeline.pool import JobPool
from nodeil.pipeline.stage import begin, training_data
from nodeil.tasks import get_task


def main() -> None:
    ctx = begin("fresh")
    p, task = ctx.params, get_task(ctx.task_name)
    demos, _, splits = training_data(ctx, task)
    artifacts = artifact_map(ctx.task_artifacts, p.fresh.methods)
    opts = RolloutOptions.from_params(p, demos)
    for method in p.fresh.methods:  # a broken checkpoint fails here, before any episode
        load_policy(method, artifacts, task, splits[0]["split"])
    per = p.fresh.episodes_per_split
    with JobPool(p.evaluate.workers) as pool:
        found = solved_seeds(pool, task.name, FRESH_SEED_BASE, p, per * len(splits), "fresh", {d.seed for d in demos})
        seeds = {s["split"]: found[i * per:(i + 1) * per] for i, s in enumerate(splits)}
        pending = {m: submit_evaluation(pool, task.name, m, artifacts, seeds, opts, seed=p.base.seed)
                   for m in p.fresh.methods}
        results = {m: job.result() for m, job in pending.items()}
    episodes_csv, summary = record_rollouts(ctx, results)
    for method, s in summary.items():
        print(f"[fresh:{task.name}] {method}: {s['success_rate_mean']:.2f} on {len(found)} fresh seeds")
    finish_rollouts(ctx, episodes_csv, summary, {**summary, "seeds": {str(k): v for k, v in seeds.items()}})


if __name__ == "__main__":
    main()
