"""ladder: the departure ladder (nodeil.experiments.ladder) — each of the default's departures set back to the
paper's value, one at a time, the studied method (NODE-IL, ``nodeil.methods.studied``: the ladder's
rungs are its dynamics.* and control.* keys) refit and rolled out on the validate stage's seeds.

Writes ``metrics/<task>/ladder.json`` (per rung: the evaluate-style summary over ``ladder.splits``
splits, what it changed, and ``default``: the validate stage's NODE-IL on the same splits and
seeds) and ``ladder_episodes.csv``. Never a test seed: the seeds are validate.json's.
"""

import dataclasses

import pandas as pd

from nodeil.evaluate.rollout import EpisodeRecord, RolloutOptions
from nodeil.evaluate.run import PendingEvaluation, record_rollouts, summarize
from nodeil.experiments.ladder import NOT_A_PARAM, RUNGS, dynamics_path, evaluate_rung_split, fit_rung
from nodeil.methods import artifact_map, studied
from nodeil.pipeline.io import read_json, write_json
from nodeil.pipeline.pool import JobPool
from nodeil.pipeline.stage import begin, training_data
from nodeil.pipeline.tracking import start_run
from nodeil.tasks import get_task


def main() -> None:
    ctx = begin("ladder")
    p, task = ctx.params, get_task(ctx.task_name)
    demos, bounds, splits = training_data(ctx, task)
    splits = splits[: p.ladder.splits]
    out = ctx.art("ladder")
    out.mkdir(parents=True, exist_ok=True)  # the declared output, also when no rung refits (one that only re-rolls)
    validated = read_json(ctx.metrics_path("validate"), "validate stage metrics")
    seeds = {int(k): v for k, v in validated["seeds"].items() if int(k) in {s["split"] for s in splits}}
    method = studied()
    default = {k: str(v) for k, v in artifact_map(ctx.task_artifacts, [method.name]).items()}
    opts = RolloutOptions.from_params(p, demos)
    # each rung as it applies to this task (the paper's skills are this task's own where it has no state-rule skills)
    rungs = [RUNGS[name].on(task) for name in p.ladder.rungs]
    with JobPool(p.evaluate.workers) as pool:
        fits = {r.name: pool.submit(fit_rung, task.name, demos, bounds, splits, r, p.control, p.dynamics,
                                    str(dynamics_path(ctx.task_artifacts)), p.base.seed, str(out / r.name), p.segment)
                for r in rungs if r.refits_control}
        pending = {}
        for r in sorted(rungs, key=lambda r: r.refits_control):  # the rungs without a refit start at once
            arts = {k: str(v) for k, v in (fits[r.name].result() if r.refits_control else default).items()}
            ropts = dataclasses.replace(opts, **r.evaluate)
            # split k's rollouts seeded as the evaluate stage's (seed * 1000 + k), on the rung's view of the task
            pending[r.name] = PendingEvaluation({
                k: pool.submit(evaluate_rung_split, task.name, r.name, method.name, arts, k, split_seeds, ropts,
                               p.base.seed * 1000 + k) for k, split_seeds in sorted(seeds.items())})
        results = {r.name: pending[r.name].result() for r in rungs}
    episodes_csv, summary = record_rollouts(ctx, results, label="rung")
    # the default: the validate stage's episodes of the method, on the same splits and seeds (same code path)
    val = pd.read_csv(ctx.metrics_path("validate").with_name("validate_episodes.csv"))
    val = val[(val.method == method.name) & val.split.isin(list(seeds))].drop(columns=["method", "source"])
    val["plan_ms"] = float("nan")  # a timing: in timings/, not in the tracked CSV
    validated_runs = {int(k): [EpisodeRecord.from_dict(r) for r in g.drop(columns="split").to_dict("records")]
                      for k, g in val.groupby("split")}
    record = {"default": summarize(validated_runs), "seeds": {str(k): v for k, v in seeds.items()},
              "not_run": NOT_A_PARAM}
    for r in rungs:
        changes = r.changes()
        if RUNGS[r.name].skills == "paper" and r.skills != "paper":
            changes["segmentation"] = "paper = the task's own (no state-rule skills)"
        record[r.name] = {**summary[r.name], "paper": r.paper, "changes": changes}
        print(f"[ladder:{task.name}] {r.name}: {summary[r.name]['success_rate_mean']:.2f} "
              f"(default {record['default']['success_rate_mean']:.2f})")
    write_json(ctx.metrics_path("ladder"), record)
    with start_run(task.name, "ladder", ctx.flat, ctx.hash) as run:
        run.log_metrics({f"{m}.success_rate_mean": s["success_rate_mean"] for m, s in summary.items()})
        run.log_artifact(episodes_csv)
    ctx.done([episodes_csv, ctx.metrics_path("ladder")])


if __name__ == "__main__":
    main()
