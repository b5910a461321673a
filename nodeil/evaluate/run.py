"""Evaluation (and any other per-job work) on one pool of spawned worker processes per stage.

Why one pool for a whole stage: a spawned worker pays ~10 s of imports (torch, mani_skill) once,
and one queue of every (method, split) job keeps both cores busy. The older layout, a fresh
pool per method over 3 splits on 2 workers, left one worker idle for a third of each method and
paid the start-up five times (Peg Insertion's evaluate: 302 s, of which ~140 s was simulation).

Each job is a top-level function plus picklable arguments, so a worker runs exactly what the
parent would; with ``workers <= 1`` jobs run in the parent, lazily, in submission order. The
results do not depend on the worker count or on scheduling: every job builds its own env and
policy, its seeds come from its arguments, and it runs on one torch thread either way.
"""

from __future__ import annotations

import multiprocessing as mp
from collections import Counter
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from nodeil.evaluate.rollout import EpisodeRecord, RolloutOptions, evaluate_policy


def _worker_init() -> None:
    import signal

    import torch

    from nodeil.signals import die_with_parent

    # a worker stops with its stage, whatever killed the stage (SIGKILL included); Ctrl-C in a
    # terminal reaches the whole process group, and the stage alone decides what to do about it
    die_with_parent(signal.SIGKILL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    # one thread per worker process: two 1-thread processes beat one 2-thread process here, and
    # 2 threads per process under contention were catastrophically slow (measured: a 2-thread torch job beside any other load ran 20-50x slower)
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)


class _Deferred:
    """The inline (workers <= 1) stand-in for a Future: runs on first ``result()``, on one torch
    thread like a worker (float results can depend on the thread count)."""

    def __init__(self, fn: Callable, args: tuple):
        self.fn, self.args, self.done, self.value = fn, args, False, None

    def result(self) -> Any:
        if not self.done:
            import torch

            threads = torch.get_num_threads()
            torch.set_num_threads(1)
            try:
                self.value, self.done = self.fn(*self.args), True
            finally:
                torch.set_num_threads(threads)
        return self.value


class JobPool:
    """``with JobPool(workers) as pool: f = pool.submit(fn, *args); ...; f.result()``."""

    def __init__(self, workers: int):
        self.workers = workers
        self.ex: ProcessPoolExecutor | None = None

    def __enter__(self) -> JobPool:
        if self.workers > 1:
            self.ex = ProcessPoolExecutor(max_workers=self.workers, mp_context=mp.get_context("spawn"),
                                          initializer=_worker_init)
        return self

    def submit(self, fn: Callable, *args: Any) -> Future | _Deferred:
        if self.ex is None:
            return _Deferred(fn, args)
        return self.ex.submit(fn, *args)

    def __exit__(self, exc_type, *exc) -> None:
        if self.ex is not None:
            if exc_type is not None:
                # an error or a stop: the running jobs' results are unwanted, end their processes now
                # (shutdown alone cancels only the queued jobs and would wait for the running ones)
                for proc in list(getattr(self.ex, "_processes", {}).values()):
                    proc.terminate()
            self.ex.shutdown(wait=exc_type is None, cancel_futures=exc_type is not None)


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

    def __init__(self, futures: dict[int, Future | _Deferred]):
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
                    opts: RolloutOptions, workers: int, sigma: float = 0.0, seed: int = 0) -> dict[int, list[EpisodeRecord]]:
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
