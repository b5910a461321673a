"""sweep: data efficiency (Fig. 5) — retrain each swept method on fewer train demos, evaluate on the same tests."""

import pandas as pd

from nodeil.evaluate.rollout import RolloutOptions
from nodeil.evaluate.run import summarize
from nodeil.experiments.sweep import (
    WITHOUT_DYNAMICS,
    points,
    subsample_train,
    train_and_evaluate,
    train_and_evaluate_without_dynamics,
)
from nodeil.pipeline.io import atomic_path, write_json
from nodeil.pipeline.pool import JobPool
from nodeil.pipeline.stage import begin, training_data
from nodeil.pipeline.tracking import start_run
from nodeil.tasks import get_task


def main() -> None:
    ctx = begin("sweep")
    p, task = ctx.params, get_task(ctx.task_name)
    demos, bounds, splits = training_data(ctx, task)
    out = ctx.art("sweep")
    opts = RolloutOptions.from_params(p, demos)
    cap = p.sweep.episodes_per_split or None
    test_seeds = {s["split"]: [demos[i].seed for i in s["test"]][:cap] for s in splits[: p.sweep.splits]}
    full_train = min(len(s["train"]) for s in splits)
    summary: dict[str, dict] = {}
    rows = []
    jobs = {}
    with JobPool(p.evaluate.workers) as pool:  # one job per (n, method): retrain, then evaluate, on a worker
        for n in points(p.sweep.train_demos, full_train):
            sub = subsample_train(splits, n, p.sweep.splits, p.base.seed)
            for method in p.sweep.methods:
                jobs[n, method] = pool.submit(train_and_evaluate, method, task.name, demos, bounds, sub, p, p.base.seed,
                                              out / f"{method}_n{n}", test_seeds, opts, p.base.seed + 2)
            if p.sweep.without_dynamics:
                jobs[n, WITHOUT_DYNAMICS] = pool.submit(train_and_evaluate_without_dynamics, task.name, demos, bounds,
                                                        sub, p, p.base.seed, out / f"{WITHOUT_DYNAMICS}_n{n}",
                                                        test_seeds, opts, p.base.seed + 2)
        results = {key: job.result() for key, job in jobs.items()}
    for (n, method), per_split in results.items():
        s = {**summarize(per_split), "n_train": n}
        summary.setdefault(method, {})[str(n)] = s
        rows += [{"method": method, "n_train": n, "split": k, **r.to_dict()} for k, recs in per_split.items()
                 for r in recs]
        with start_run(task.name, "sweep", ctx.flat, ctx.hash, method=method, extra_tags={"n_train": str(n)}) as run:
            run.log_metrics(s)
    episodes_csv = ctx.metrics_path("sweep").with_name("sweep_episodes.csv")
    with atomic_path(episodes_csv) as tmp:
        pd.DataFrame(rows).to_csv(tmp, index=False)
    write_json(ctx.metrics_path("sweep"), {"full_train": full_train, "points": summary})
    ctx.done([out, episodes_csv, ctx.metrics_path("sweep")])


if __name__ == "__main__":  # spawned evaluation workers re-import this module
    main()
