"""A stage's jobs on a Dask distributed cluster: ``NODEIL_SCHEDULER=tcp://host:port`` (docs/cluster.md).

``nodeil.pipeline.pool.JobPool`` hands every job here when the variable is set; unset, the pool reads two names
of this module and ``distributed`` is never imported, so the default path is the process pool exactly as
before. The variable is no param on purpose: no stage declares it, so switching executors reruns nothing
in DVC.

A job is the same top-level function and arguments as a process-pool job, run on a worker by
``run_job``, which gives it what a pool worker gets from ``nodeil.pipeline.pool._worker_init``: one torch
thread and flushed denormals, set in the thread that runs the job (both are per-thread state, so a
WorkerPlugin, which runs in the worker's event-loop thread, would not reach it). Jobs take their
seeds from their arguments, so their results are byte-identical to the process pool's. On top of
that the worker runs the job in the stage's working directory (stages use relative paths:
``artifacts/<task>/...``) and refuses to run it with other code than the stage's.

Why Dask rather than Ray: ``distributed.Client`` returns futures with the ``concurrent.futures``
``result()`` the stages already call, needs no service beyond its own scheduler and workers, and
probes no cloud metadata. A lost worker's job is rerun by the scheduler on another worker (up to
its ``allowed-failures``, 3 by default); past that, ``result()`` raises ClusterJobError naming it.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
import uuid
from collections.abc import Callable
from contextvars import ContextVar
from functools import cache
from pathlib import Path
from typing import Any

SCHEDULER_ENV = "NODEIL_SCHEDULER"
#: True while run_job runs a job on a Dask worker: nodeil.pipeline.pool.JobPool then runs the job's own pools inline
IN_CLUSTER_JOB: ContextVar[bool] = ContextVar("IN_CLUSTER_JOB", default=False)
#: seconds to reach the scheduler before giving up: long enough for a busy scheduler, short enough
#: that a wrong address fails at once instead of after distributed's default 30 s
CONNECT_TIMEOUT_S = 5


class SchedulerUnreachable(RuntimeError):
    """No Dask scheduler answered at NODEIL_SCHEDULER's address."""


class ClusterJobError(RuntimeError):
    """A job the cluster could not finish (its workers kept dying, or the scheduler went away)."""


def code_fingerprint(package: Path) -> str:
    """sha256 of the ``nodeil`` package's code at ``package``: every ``*.py``, its path and its bytes
    (only the code: a copy of the checkout, scripts/reproduce.sh's, has the same hash)."""
    h = hashlib.sha256()
    for f in sorted(package.rglob("*.py")):
        h.update(f.relative_to(package).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


@cache
def local_code() -> tuple[str, str]:
    """(folder, fingerprint) of the nodeil this process imported, hashed once: a worker keeps the
    modules it imported, so a checkout edited after it started is caught as a mismatch."""
    folder = Path(__file__).resolve().parents[1]  # the nodeil package
    return str(folder), code_fingerprint(folder)


def run_job(cwd: str, code: str, fn: Callable, *args: Any) -> Any:
    """On a Dask worker: ``fn(*args)`` as a process-pool worker would run it (one torch thread,
    flushed denormals), in the stage's working directory ``cwd``, its own pools inline."""
    import torch
    from distributed import get_worker

    worker = get_worker()
    if worker.state.nthreads != 1:
        # two jobs in one process would share torch's global RNG, the working directory and this
        # thread count: the results would depend on which jobs met on a worker
        raise RuntimeError(f"dask worker {worker.address} runs {worker.state.nthreads} threads; nodeil jobs need one "
                           f"job per process: start workers with --nthreads 1 (and --nworkers for more)")
    folder, mine = local_code()
    if mine != code:
        raise RuntimeError(f"dask worker {worker.address} imported other nodeil code ({folder}) than the stage's: give "
                           f"every worker this checkout (same commit, same edits) on its PYTHONPATH and restart the "
                           f"workers after an edit (docs/cluster.md)")
    if not os.path.isdir(cwd):
        raise FileNotFoundError(f"dask worker {worker.address} has no folder {cwd} (the stage's working directory): "
                                f"the checkout must be at the same path on every worker host (a shared filesystem)")
    threads, back = torch.get_num_threads(), os.getcwd()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    token = IN_CLUSTER_JOB.set(True)
    os.chdir(cwd)
    try:
        return fn(*args)
    finally:
        os.chdir(back)
        IN_CLUSTER_JOB.reset(token)
        torch.set_num_threads(threads)


class ClusterJob:
    """One submitted job: ``result()`` as a concurrent.futures Future's, with errors that say what to do."""

    def __init__(self, future: Any, name: str, address: str):
        self.future, self.name, self.address = future, name, address

    def result(self) -> Any:
        from distributed import KilledWorker
        from distributed.client import CancelledError

        try:
            return self.future.result()
        except KilledWorker as e:
            raise ClusterJobError(f"job {self.name} killed every worker that ran it (the last: "
                                  f"{e.last_worker.address}); the scheduler at {self.address} gave up: read those "
                                  "workers' logs (out of memory? raise dask worker --memory-limit)") from None
        except (CancelledError, OSError) as e:
            if self.future.status == "error":  # the job's own error (a missing checkpoint, say), as it is
                raise
            why = " ".join(str(e).split())  # (Dask's reason spans lines)
            raise ClusterJobError(f"job {self.name} was lost with the Dask scheduler at {self.address} "
                                  f"({type(e).__name__}: {why}): restart the scheduler and its workers, then rerun "
                                  f"(dvc repro reruns only what did not finish)") from None


class ClusterPool:
    """The cluster side of a JobPool: one Client to ``address`` for the pool's life."""

    def __init__(self, address: str):
        try:
            from distributed import Client
        except ImportError:
            raise RuntimeError(f"{SCHEDULER_ENV}={address} is set but the distributed package is not installed: "
                               f"pip install -r requirements.lock, or unset {SCHEDULER_ENV} to use this machine's "
                               f"process pool") from None
        try:
            self.client = Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as e:
            raise SchedulerUnreachable(
                f"no Dask scheduler answered at {address} ({SCHEDULER_ENV}) within {CONNECT_TIMEOUT_S} s "
                f"({type(e).__name__}: {e}): start one there (dask scheduler, then dask worker {address} "
                f"--nthreads 1; docs/cluster.md), fix the address, or unset {SCHEDULER_ENV} to use this machine's "
                f"process pool") from None
        self.address = address
        self.cwd = os.getcwd()
        self.code = local_code()[1]
        self.futures: list[Any] = []
        if not self.client.scheduler_info().get("workers"):
            print(f"[nodeil.pipeline.cluster] the scheduler at {address} has no workers yet: jobs wait until one joins "
                  f"(dask worker {address} --nthreads 1)", file=sys.stderr)

    def submit(self, fn: Callable, *args: Any) -> ClusterJob:
        # pure=False: a job is never deduplicated with an identical one (as in a process pool);
        # the key names the job function in the dashboard and the worker logs
        key = f"{fn.__name__}-{uuid.uuid4().hex}"
        future = self.client.submit(run_job, self.cwd, self.code, fn, *args, pure=False, key=key)
        self.futures.append(future)
        return ClusterJob(future, key, self.address)

    def close(self, failed: bool) -> None:
        """As ProcessPoolExecutor.shutdown: on success wait for every job (results taken or not), on
        an error or a stop cancel them. A job already running finishes on its worker (Dask cannot
        interrupt it; a long one can be ended by restarting that worker) and its result is dropped."""
        from distributed import wait
        from distributed.client import CancelledError

        if failed:
            # the stage fails already: a cancel or close that cannot reach a dead scheduler must not
            # replace the error that says why
            with contextlib.suppress(Exception, CancelledError):
                self.client.cancel(self.futures, force=True)
            with contextlib.suppress(Exception, CancelledError):
                self.client.close()
            return
        try:
            with self.client.as_current(), contextlib.suppress(CancelledError):
                wait(self.futures)  # (a cancelled job's result(), if taken, already raised)
        finally:
            self.client.close()
