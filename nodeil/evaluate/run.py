"""Evaluate a method on every split's test episodes, splits in parallel processes."""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from nodeil.evaluate.rollout import EpisodeRecord, RolloutOptions, evaluate_policy


def _one_split(args) -> tuple[int, list[dict]]:
    task_name, method, artifacts, split, seeds, opts, sigma, noise_seed = args
    import torch

    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    from nodeil.methods import load_policy
    from nodeil.tasks import get_task

    task = get_task(task_name)
    policy = load_policy(method, {k: Path(v) for k, v in artifacts.items()}, task, split)
    recs = evaluate_policy(task, policy, seeds, opts, sigma, noise_seed, desc=f"{method} split{split} σ={sigma}")
    return split, [r.to_dict() for r in recs]


def evaluate_splits(task_name: str, method: str, artifacts: dict[str, Path], test_seeds: dict[int, list[int]],
                    opts: RolloutOptions, workers: int, sigma: float = 0.0, seed: int = 0) -> dict[int, list[EpisodeRecord]]:
    jobs = [(task_name, method, {k: str(v) for k, v in artifacts.items()}, k, seeds, opts, sigma, seed * 1000 + k)
            for k, seeds in sorted(test_seeds.items())]
    if workers <= 1 or len(jobs) == 1:
        results = [_one_split(j) for j in jobs]
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
            results = list(ex.map(_one_split, jobs))
    return {k: [EpisodeRecord.from_dict(r) for r in recs] for k, recs in results}


def summarize(per_split: dict[int, list[EpisodeRecord]]) -> dict[str, float]:
    """Mean +- std over splits of each split's mean (the paper's protocol)."""
    from nodeil.evaluate.rollout import aggregate

    aggs = [aggregate(r) for _, r in sorted(per_split.items())]
    out = {}
    extras = sorted({k for a in aggs for k in a if k.startswith("extra_")})
    for key in ("success_rate", "translation_error_m", "rotation_error_deg", "plan_ms", *extras):
        vals = np.array([a.get(key, np.nan) for a in aggs])
        out[f"{key}_mean"] = float(vals.mean())
        out[f"{key}_std"] = float(vals.std())
    # how far episodes got through the skill chain: the first diagnostic when success is low
    finals = np.array([r.final_skill for _, recs in sorted(per_split.items()) for r in recs])
    for k in range(int(finals.max()) + 1 if len(finals) else 0):
        out[f"reached_skill{k}_rate"] = float((finals >= k).mean())
    out["n_splits"] = len(aggs)
    out["episodes_per_split"] = int(np.mean([a["n_episodes"] for a in aggs]))
    return out
