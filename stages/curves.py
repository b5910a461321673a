"""curves: each baseline's learning curve — success on validation episodes against its budget.

Every (method, factor) point retrains the method on split ``curves.split``'s train demos with its
budget scaled (nodeil.curves) and rolls it out from fresh validation seeds the expert solves;
no split's test demos are touched. Writes ``metrics/<task>/curves.json`` (per method: the points,
and whether the profile's budget was budget-limited), ``curves.csv`` (one row per point, for
``dvc plots``); the report stage draws them (reports/fig_curves.png) and marks Table II.
"""

import pandas as pd

from nodeil.curves import (
    budget,
    candidate_seeds,
    expert_solved,
    fit_and_validate,
    scaled_params,
    summarize_curve,
)
from nodeil.evaluate.rollout import RolloutOptions, aggregate
from nodeil.evaluate.run import JobPool
from nodeil.io import atomic_path, write_json
from nodeil.stage import begin, training_data
from nodeil.tasks import get_task
from nodeil.tracking import start_run


def validation_seeds(pool: JobPool, p, task_name: str) -> list[int]:
    """The first ``curves.episodes`` seeds of the validation range that the expert solves."""
    n, found, tried = p.curves.episodes, [], 0
    while len(found) < n:
        if tried >= 4 * n + 8:
            raise SystemExit(f"[curves:{task_name}] the feedback expert solved {len(found)} of {tried} validation seeds "
                             f"(needed {n}): check the expert (the demos stage's expert_success_rate)")
        batch = candidate_seeds(p.base.seed, tried + 2 * (n - len(found)))[tried:]
        solved = pool.submit(expert_solved, task_name, batch, p.demos.max_episode_steps, p.demos.tail_steps).result()
        found += [s for s, ok in zip(batch, solved) if ok]
        tried += len(batch)
    return sorted(found[:n])


def main() -> None:
    ctx = begin("curves")
    p, task = ctx.params, get_task(ctx.task_name)
    demos, bounds, splits = training_data(ctx, task)
    split = splits[p.curves.split]
    out = ctx.art("curves")
    opts = RolloutOptions.from_params(p, demos)
    with JobPool(p.evaluate.workers) as pool:
        seeds = validation_seeds(pool, p, task.name)
        if set(seeds) & {d.seed for d in demos}:
            raise SystemExit(f"[curves:{task.name}] validation seeds overlap demo seeds: change nodeil.curves.CURVE_SEED_BASE")
        jobs = {}
        for method in p.curves.methods:
            for f in p.curves.factors:
                pf = scaled_params(p, method, f, task.name)
                jobs[method, f] = (budget(pf, method, task.name), pool.submit(
                    fit_and_validate, method, task.name, demos, bounds, split, pf, p.base.seed, out / f"{method}_x{f:g}",
                    seeds, opts, p.base.seed + 3))
        results = {key: (b, job.result()) for key, (b, job) in jobs.items()}
    summary, rows = {}, []
    for method in p.curves.methods:
        fs = list(p.curves.factors)
        got = [results[method, f] for f in fs]
        success = [aggregate(recs)["success_rate"] for _, (recs, _) in got]
        summary[method] = summarize_curve(method, fs, [b for b, _ in got], success, [m for _, (_, m) in got],
                                          p.curves.rise_tolerance)
        rows += [{"method": method, **pt} for pt in summary[method]["points"]]
        with start_run(task.name, "curves", ctx.flat, ctx.hash, method=method) as run:
            pts = summary[method]["points"]
            run.log_curve("val_success_rate", [q["budget"] for q in pts], [q["success_rate"] for q in pts])
            run.log_curve("objective", [q["budget"] for q in pts], [q["objective"] for q in pts])
            run.log_metrics({"budget_limited": float(summary[method]["budget_limited"]),
                             "profile_success_rate": summary[method]["profile_success_rate"]})
        flag = summary[method]["verdict"] + (": budget-limited" if summary[method]["budget_limited"] else "")
        print(f"[curves:{task.name}] {method}: " + ", ".join(f"{q['budget']}: {q['success_rate']:.2f}"
                                                          for q in summary[method]["points"]) + f" ({flag})")
    csv = ctx.metrics_path("curves").with_name("curves.csv")
    with atomic_path(csv) as tmp:
        pd.DataFrame(rows).to_csv(tmp, index=False)
    record = {"validation_seeds": seeds, "episodes": len(seeds), "split": p.curves.split,
              "rise_tolerance": p.curves.rise_tolerance, "methods": summary}
    write_json(ctx.metrics_path("curves"), record)
    ctx.done([csv, ctx.metrics_path("curves")])


if __name__ == "__main__":  # spawned workers re-import this module
    main()
