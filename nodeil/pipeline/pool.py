"""One pool of spawned worker processes for a stage's independent jobs (rollouts, refits, demos).

Why one pool for a whole stage: a spawned worker pays ~10 s of imports (torch, mani_skill) once,
and one queue of every job keeps both cores busy. The older layout, a fresh pool per method over
3 splits on 2 workers, left one worker idle for a third of each method and paid the start-up
five times (Peg Insertion's evaluate: 302 s, of which ~140 s was simulation).

Each job is a top-level function plus picklable arguments, so a worker runs exactly what the
parent would; with ``workers <= 1`` jobs run in the parent, lazily, in submission order, on one
torch thread like a worker. Results then do not depend on the worker count, as long as each job
builds its own env and model and takes its seeds from its arguments. This module imports nothing
of nodeil but ``nodeil.pipeline.signals`` and ``nodeil.pipeline.cluster`` (which imports nothing of nodeil, and imports
``distributed`` only once ``NODEIL_SCHEDULER`` is set), so any module (a method's fit included) can use it.

With ``NODEIL_SCHEDULER=tcp://host:port`` set, every job (at any ``workers``) goes to that Dask
scheduler instead (nodeil.pipeline.cluster, docs/cluster.md): the same function and arguments on a worker
process of one torch thread, so the same results. A job's own pools (the sweep's GAIL fit, say)
then run inline on its worker: the cluster already spreads the jobs.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Protocol

from nodeil.pipeline.cluster import IN_CLUSTER_JOB, SCHEDULER_ENV, ClusterPool


class Job(Protocol):
    """What ``JobPool.submit`` returns: a Future, the inline stand-in, or a cluster job."""

    def result(self) -> Any: ...


def _worker_init() -> None:
    import signal

    import torch

    from nodeil.pipeline.signals import die_with_parent

    # a worker stops with its stage, whatever killed the stage (SIGKILL included); Ctrl-C in a
    # terminal reaches the whole process group, and the stage alone decides what to do about it
    die_with_parent(signal.SIGKILL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    # one thread per worker process: two 1-thread processes beat one 2-thread process here, and
    # 2 threads per process under contention were catastrophically slow (measured: a 2-thread torch
    # job beside any other load ran 20-50x slower)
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
        self.workers = workers  # kept as given on a cluster too: callers cut their jobs by it
        self.ex: ProcessPoolExecutor | None = None
        self.cluster: ClusterPool | None = None

    def __enter__(self) -> JobPool:
        # inside a cluster job, its own pools run inline: a Dask worker is a daemon process, which may
        # start no process pool, and the cluster already spreads the jobs
        nested = IN_CLUSTER_JOB.get()
        address = os.environ.get(SCHEDULER_ENV, "")
        if address and not nested:
            self.cluster = ClusterPool(address)
        elif self.workers > 1 and not nested:
            self.ex = ProcessPoolExecutor(max_workers=self.workers, mp_context=mp.get_context("spawn"),
                                          initializer=_worker_init)
        return self

    def submit(self, fn: Callable, *args: Any) -> Job:
        if self.cluster is not None:
            return self.cluster.submit(fn, *args)
        if self.ex is None:
            return _Deferred(fn, args)
        return self.ex.submit(fn, *args)

    def __exit__(self, exc_type, *exc) -> None:
        if self.cluster is not None:
            self.cluster.close(failed=exc_type is not None)
        if self.ex is not None:
            if exc_type is not None:
                # an error or a stop: the running jobs' results are unwanted, end their processes now
                # (shutdown alone cancels only the queued jobs and would wait for the running ones)
                for proc in list(getattr(self.ex, "_processes", {}).values()):
                    proc.terminate()
            self.ex.shutdown(wait=exc_type is None, cancel_futures=exc_type is not None)
