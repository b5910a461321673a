"""curves: each baseline's learning curve — success on validation episodes against its budget.

Every (method, factor) point but factor 1 retrains the method on split ``curves.split``'s train
demos with its budget scaled (nodeil.experiments.curves); factor 1 is the baseline stage's own model of that
split, the one Table II tests. Each is rolled out from fresh validation seeds the expert solves;
no split's test demos are touched. Writes ``metrics/<task>/curves.json`` (per method: the points,
and whether the profile's budget was budget-limited), ``curves.csv`` (one row per point, for
``dvc plots``); the report stage draws them (reports/fig_curves.png) and marks Table II.
"""

import math

import pandas as pd

from nodeil.evaluate.rollout import EpisodeRecord, RolloutOptions, aggregate
from nodeil.evaluate.run import evaluate_one_split
from nodeil.evaluate.seeds import CURVE_SEED_BASE, solved_seeds
from nodeil.experiments.curves import fit_point, summarize_curve
from nodeil.methods import artifact_map, budget, scaled_params, task_budgets
from nodeil.pipeline.io import atomic_path, read_json, write_json
from nodeil.pipeline.pool import JobPool
from nodeil.pipeline.stage import begin, training_data
from nodeil.pipeline.tracking import start_run
from nodeil.tasks import get_task


def main() -> None:
    ctx = begin("curves")
    task = get_task(ctx.task_name)
    # factor 1 is the task's budget (budgets.factor_per_task), the one its baseline stages fit
    p = task_budgets(ctx.params, task.name)
    demos, bounds, splits = training_data(ctx, task)
    split = splits[p.curves.split]
    out = ctx.art("curves")
    opts = RolloutOptions.from_params(p, demos)
    eval_seed = p.base.seed + 3
    with JobPool(p.evaluate.workers) as pool:
        # queue order keeps both workers busy: the seed search first (the rollouts wait on it), then
        # the refits; factor 1 is the baseline stage's own model of this split, rolled out, not refit
        seeds = solved_seeds(pool, task.name, CURVE_SEED_BASE, p, p.curves.episodes, "curves", {d.seed for d in demos})
        fits, rollouts, fit_metrics, budgets = {}, {}, {}, {}
        for method in p.curves.methods:
            for f in p.curves.factors:
                pf = scaled_params(p, method, f, task.name)
                budgets[method, f] = budget(pf, method, task.name)
                if math.isclose(f, 1.0):
                    fit_metrics[method, f] = read_json(ctx.metrics_path(method), f"{method} metrics")
                    rollouts[method, f] = pool.submit(evaluate_one_split, task.name, method,
                                                      {k: str(v)
                                                       for k, v in artifact_map(ctx.task_artifacts, [method]).items()},
                                                      split["split"], seeds, opts, 0.0, eval_seed)
                else:
                    fits[method, f] = pool.submit(fit_point, method, task.name, demos, bounds, split, pf, p.base.seed,
                                                  out / f"{method}_x{f:g}")
        for key, job in fits.items():
            artifacts, fit_metrics[key] = job.result()
            rollouts[key] = pool.submit(evaluate_one_split, task.name, key[0], artifacts, 0, seeds, opts, 0.0,
                                        eval_seed)
        records = {key: [EpisodeRecord.from_dict(r) for r in job.result()] for key, job in rollouts.items()}
    summary, rows = {}, []
    for method in p.curves.methods:
        fs = list(p.curves.factors)
        success = [aggregate(records[method, f])["success_rate"] for f in fs]
        summary[method] = summarize_curve(method, fs, [budgets[method, f] for f in fs], success,
                                          [fit_metrics[method, f] for f in fs], p.curves.rise_tolerance)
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
