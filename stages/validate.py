"""validate: each split's policies on validation initial states, never a test seed.

The initial states are the split's validation demos' seeds (the demos held out of its train set for
checkpoint selection) and fresh seeds in no split that the expert solves (nodeil.evaluate.seeds);
the rollouts are the evaluate stage's, on the same code path. Every tuned departure of the profile
is chosen on these numbers (README: the departures table; e.g. ``dvc exp run -S
control.action_weight=100`` and compare ``metrics/<task>/validate.json``). Writes
``metrics/<task>/validate.json`` (per method: the evaluate stage's summary, plus the success rate
by source) and ``validate_episodes.csv`` (column ``source``: ``val_demo`` or ``fresh_val``).
"""

from nodeil.evaluate.rollout import RolloutOptions, aggregate
from nodeil.evaluate.run import finish_rollouts, record_rollouts, submit_evaluation
from nodeil.evaluate.seeds import VALIDATE_SEED_BASE, solved_seeds
from nodeil.methods import artifact_map, load_policy
from nodeil.pipeline.pool import JobPool
from nodeil.pipeline.stage import begin, training_data
from nodeil.tasks import get_task

VAL_DEMO, FRESH_VAL = "val_demo", "fresh_val"


def main() -> None:
    ctx = begin("validate")
    p, task = ctx.params, get_task(ctx.task_name)
    demos, _, splits = training_data(ctx, task)
    artifacts = artifact_map(ctx.task_artifacts, p.validate.methods)
    opts = RolloutOptions.from_params(p, demos)
    for method in p.validate.methods:  # a broken checkpoint fails here, before any episode
        load_policy(method, artifacts, task, splits[0]["split"])
    val_seeds = {s["split"]: [demos[i].seed for i in s["val"]][: p.validate.val_demo_episodes or None] for s in splits}
    with JobPool(p.evaluate.workers) as pool:
        fresh = solved_seeds(pool, task.name, VALIDATE_SEED_BASE, p, p.validate.fresh_episodes, "validate",
                             {d.seed for d in demos})
        seeds = {k: v + fresh for k, v in val_seeds.items()}
        pending = {m: submit_evaluation(pool, task.name, m, artifacts, seeds, opts, seed=p.base.seed)
                   for m in p.validate.methods}
        results = {m: job.result() for m, job in pending.items()}
    source = ({s: {"source": VAL_DEMO} for v in val_seeds.values() for s in v}
              | {s: {"source": FRESH_VAL} for s in fresh})
    episodes_csv, summary = record_rollouts(ctx, results, source)
    for method, per_split in results.items():
        recs = [r for rs in per_split.values() for r in rs]
        for label in (VAL_DEMO, FRESH_VAL):
            mine = [r for r in recs if source[r.seed]["source"] == label]
            if mine:
                summary[method][f"success_rate_{label}"] = aggregate(mine)["success_rate"]
                summary[method][f"episodes_{label}"] = len(mine)
        print(f"[validate:{task.name}] {method}: {summary[method]['success_rate_mean']:.2f} on "
              f"{len(recs)} validation episodes")
    finish_rollouts(ctx, episodes_csv, summary, {**summary, "seeds": {str(k): v for k, v in seeds.items()}})


if __name__ == "__main__":
    main()
