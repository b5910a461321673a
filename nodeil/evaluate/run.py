"""Evaluate a method on every split's test episodes, splits in parallel processes."""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from nodeil.evaluate.rollout import EpisodeRecord, evaluate_policy


def _one_split(args) -> tuple[int, list[dict]]:
    task_name, method, artifacts, split, seeds, max_steps, settle_tol, threshold, sigma, noise_seed, max_step = args
    import torch

    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    from nodeil.methods import load_policy
    from nodeil.tasks import get_task

    task = get_task(task_name)
    policy = load_policy(method, {k: Path(v) for k, v in artifacts.items()}, task, split)
    recs = evaluate_policy(task, policy, seeds, max_steps, settle_tol, threshold, sigma, noise_seed,
                           desc=f"{method} split{split} σ={sigma}", max_tcp_step=max_step)
    return split, [r.to_dict() for r in recs]


def evaluate_splits(task_name: str, method: str, artifacts: dict[str, Path], test_seeds: dict[int, list[int]],
                    max_steps: int, settle_tol: float, threshold: float, workers: int, sigma: float = 0.0,
                    seed: int = 0, max_tcp_step: float = 0.0) -> dict[int, list[EpisodeRecord]]:
    jobs = [(task_name, method, {k: str(v) for k, v in artifacts.items()}, k, seeds, max_steps, settle_tol, threshold,
             sigma, seed * 1000 + k, max_tcp_step) for k, seeds in sorted(test_seeds.items())]
    if workers <= 1 or len(jobs) == 1:
        results = [_one_split(j) for j in jobs]
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
            results = list(ex.map(_one_split, jobs))
    return {k: [EpisodeRecord(**r) for r in recs] for k, recs in results}


def summarize(per_split: dict[int, list[EpisodeRecord]]) -> dict[str, float]:
    """Mean +- std over splits of each split's mean (the paper's protocol)."""
    from nodeil.evaluate.rollout import aggregate

    aggs = [aggregate(r) for _, r in sorted(per_split.items())]
    out = {}
    for key in ("success_rate", "translation_error_m", "rotation_error_deg", "plan_ms"):
        vals = np.array([a[key] for a in aggs])
        out[f"{key}_mean"] = float(vals.mean())
        out[f"{key}_std"] = float(vals.std())
    out["n_splits"] = len(aggs)
    out["episodes_per_split"] = int(np.mean([a["n_episodes"] for a in aggs]))
    return out
