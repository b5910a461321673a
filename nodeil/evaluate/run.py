"""Evaluation jobs on a stage's worker pool (nodeil.pipeline.pool.JobPool): one job per (method, split),
every job building its own env and policy, so the records do not depend on the worker count."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from nodeil.evaluate.rollout import EpisodeRecord, RolloutOptions, evaluate_policy
from nodeil.pipeline.pool import Job, JobPool


def evaluate_one_split(task_name: str, method: str, artifacts: dict[str, str], split: int, seeds: list[int],
                       opts: RolloutOptions, sigma: float, noise_seed: int) -> list[dict]:
    """One job: ``method``'s policy for ``split`` on the episodes ``seeds``; records as dicts."""
    from nodeil.methods import load_policy
    from nodeil.tasks import get_task

    task = get_task(task_name)
    policy = load_policy(method, {k: Path(v) for k, v in artifacts.items()}, task, split)
    recs = evaluate_policy(task, policy, seeds, opts, sigma, noise_seed, desc=f"{method} split{split} σ={sigma}")
    return [r.to_dict() for r in recs]


class PendingEvaluation:
    """Every split of one (method, artifacts, sigma) request, queued on a JobPool."""

    def __init__(self, futures: dict[int, Job]):
        self.futures = futures

    def result(self) -> dict[int, list[EpisodeRecord]]:
        return {k: [EpisodeRecord.from_dict(r) for r in f.result()] for k, f in sorted(self.futures.items())}


def submit_evaluation(pool: JobPool, task_name: str, method: str, artifacts: dict[str, Path],
                      test_seeds: dict[int, list[int]], opts: RolloutOptions, sigma: float = 0.0,
                      seed: int = 0) -> PendingEvaluation:
    """Queue one job per split; split k's observation noise is seeded with seed * 1000 + k."""
    arts = {k: str(v) for k, v in artifacts.items()}
    return PendingEvaluation({k: pool.submit(evaluate_one_split, task_name, method, arts, k, seeds, opts, sigma,
                                             seed * 1000 + k)
                              for k, seeds in sorted(test_seeds.items())})


def evaluate_splits(task_name: str, method: str, artifacts: dict[str, Path], test_seeds: dict[int, list[int]],
                    opts: RolloutOptions, workers: int, sigma: float = 0.0,
                    seed: int = 0) -> dict[int, list[EpisodeRecord]]:
    """One request on a pool of its own (callers with several requests share one JobPool)."""
    with JobPool(min(workers, len(test_seeds))) as pool:
        return submit_evaluation(pool, task_name, method, artifacts, test_seeds, opts, sigma, seed).result()


def summarize(per_split: dict[int, list[EpisodeRecord]]) -> dict[str, float]:
    """Mean +- std over splits of each split's mean (the paper's protocol)."""
    from nodeil.evaluate.rollout import aggregate

    aggs = [aggregate(r) for _, r in sorted(per_split.items())]
    out = {}
    extras = sorted({k for a in aggs for k in a if k.startswith("extra_")})
    for key in ("success_rate", "translation_error_m", "rotation_error_deg", "plan_ms", "grasp_held", *extras):
        vals = np.array([a.get(key, np.nan) for a in aggs])
        out[f"{key}_mean"] = float(vals.mean())
        out[f"{key}_std"] = float(vals.std())
    # how far episodes got through the skill chain: the first diagnostic when success is low
    recs_all = [r for _, recs in sorted(per_split.items()) for r in recs]
    reached = np.array([max(r.max_skill, r.final_skill) for r in recs_all])
    success = np.array([r.success for r in recs_all])
    n_skills = int(reached.max()) + 1 if len(reached) else 0
    for k in range(n_skills):
        # entered: the tracker got to skill k at some step; completed: it went past k (or, for the
        # last skill, the task succeeded). An empty grasp is not a completed reach (the tracker
        # returns to reach), so a grasp skill "entered" on air is not "completed".
        out[f"entered_skill{k}_rate"] = float((reached >= k).mean())
        out[f"completed_skill{k}_rate"] = float(((reached > k) | (success > 0)).mean())
    for label, count in sorted(Counter(r.failure for r in recs_all if r.failure).items()):
        out[f"outcome_{label}"] = count
    out["n_splits"] = len(aggs)
    out["episodes_per_split"] = int(np.mean([a["n_episodes"] for a in aggs]))
    return out


def record_rollouts(ctx, results: dict[str, dict[int, list[EpisodeRecord]]],
                    columns: dict[int, dict] | None = None, label: str = "method") -> tuple[Path, dict]:
    """What every rollout stage (evaluate, validate, fresh) keeps of its episodes: one MLflow run per
    (method, split), the per-episode CSV ``metrics/<task>/<stage>_episodes.csv`` and the per-method
    summary (mean +- std over splits); (the CSV's path, the summary) back. ``columns``: extra
    per-episode columns by seed (the validate stage's ``source``); ``label``: the CSV column that names
    the keys of ``results`` (the ladder's are rungs)."""
    import pandas as pd

    from nodeil.evaluate.rollout import aggregate
    from nodeil.pipeline.io import atomic_path
    from nodeil.pipeline.tracking import start_run

    rows, summary = [], {}
    for method, per_split in results.items():
        for k, recs in per_split.items():
            with start_run(ctx.task_name, ctx.name, ctx.flat, ctx.hash, method=method, split=k) as run:
                run.log_metrics(aggregate(recs))
            rows += [{label: method, "split": k, **r.to_dict(), **(columns or {}).get(r.seed, {})} for r in recs]
        summary[method] = summarize(per_split)
    episodes_csv = ctx.metrics_path(ctx.name).with_name(f"{ctx.name}_episodes.csv")
    with atomic_path(episodes_csv) as tmp:
        pd.DataFrame(rows).to_csv(tmp, index=False)
    return episodes_csv, summary


def finish_rollouts(ctx, episodes_csv: Path, summary: dict, record: dict, artifacts: list[Path] | None = None) -> None:
    """The end of a rollout stage (evaluate, validate, fresh): ``record`` written as the stage's
    metrics file, one stage-level MLflow run with every method's summary and the episode CSV (and
    ``artifacts``), and the stage marked done."""
    from nodeil.pipeline.io import write_json
    from nodeil.pipeline.tracking import start_run

    write_json(ctx.metrics_path(ctx.name), record)
    with start_run(ctx.task_name, ctx.name, ctx.flat, ctx.hash) as run:
        run.log_metrics({f"{m}.{k}": v for m, s in summary.items() for k, v in s.items()})
        for path in (episodes_csv, *(artifacts or [])):
            run.log_artifact(path)
    ctx.done([episodes_csv, ctx.metrics_path(ctx.name), *(artifacts or [])])
