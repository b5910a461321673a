"""A real Dask cluster on 127.0.0.1 for the tests: one ``dask scheduler`` and ``workers`` single-thread
``dask worker`` processes (each with its nanny, as docs/cluster.md starts them), plus the job
functions the tests send it. Workers import this module by name, so their PYTHONPATH holds tests/.

Every process runs in a session of its own and gets SIGTERM when the test process dies
(prctl PDEATHSIG); ``local_cluster`` ends the sessions on the way out, failure or not.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


@dataclass
class Cluster:
    address: str
    scheduler_file: Path
    procs: list[subprocess.Popen]

    def client(self):
        from distributed import Client

        return Client(self.address, timeout=10, set_as_default=False)

    def worker_pids(self) -> dict[str, int]:
        """{worker address: pid of the process that runs its jobs (the nanny's child)}."""
        with self.client() as c:
            return c.run(os.getpid)

    def task_prefixes(self) -> set[str]:
        """The job functions the scheduler has run (keys are ``<function>-<uuid>``, nodeil.pipeline.cluster)."""
        with self.client() as c:
            return set(c.run_on_scheduler(lambda dask_scheduler: list(dask_scheduler.task_prefixes)))


_LIBC = ctypes.CDLL(None, use_errno=True)  # loaded here: the forked child before exec only calls it


def _die_with_test() -> None:
    _LIBC.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG (as nodeil.pipeline.signals.die_with_parent)


def _start(args: list[str], log: Path, env: dict[str, str]) -> subprocess.Popen:
    out = open(log, "w")  # noqa: SIM115 (the process owns it until it ends)
    return subprocess.Popen([sys.executable, "-m", *args], stdout=out, stderr=subprocess.STDOUT, env=env,
                            start_new_session=True, preexec_fn=_die_with_test)


def _stop(procs: list[subprocess.Popen]) -> None:
    for sig, wait in ((signal.SIGTERM, 15), (signal.SIGKILL, 5)):
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, sig)  # the session: the nanny and the worker process it started
        deadline = time.time() + wait
        for p in procs:
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(max(0.1, deadline - time.time()))
        if all(p.poll() is not None for p in procs):
            return


@contextlib.contextmanager
def local_cluster(tmp: Path, workers: int = 2, pythonpath: str = f"{REPO}{os.pathsep}{REPO / 'tests'}",
                  start_timeout: float = 180) -> Iterator[Cluster]:
    """Scheduler and ``workers`` workers on 127.0.0.1 (random ports, no dashboards), up and registered."""
    tmp.mkdir(parents=True, exist_ok=True)
    env = {k: v for k, v in os.environ.items() if k != "NODEIL_SCHEDULER"}
    env.update(PYTHONPATH=pythonpath, MLFLOW_DISABLE_TELEMETRY="true")
    sched_file = tmp / "scheduler.json"
    procs = [_start(["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                     "--scheduler-file", str(sched_file)], tmp / "scheduler.log", env)]
    try:
        deadline = time.time() + start_timeout
        while not sched_file.exists() and time.time() < deadline and procs[0].poll() is None:
            time.sleep(0.2)
        assert sched_file.exists(), f"the scheduler did not start:\n{(tmp / 'scheduler.log').read_text()[-3000:]}"
        address = json.loads(sched_file.read_text())["address"]
        for i in range(workers):
            procs.append(_start(["distributed.cli.dask_worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                                 "--nworkers", "1", "--no-dashboard", "--name", f"w{i}", "--death-timeout", "60",
                                 "--local-directory", str(tmp / f"w{i}")], tmp / f"worker{i}.log", env))
        cluster = Cluster(address, sched_file, procs)
        with cluster.client() as c:
            c.wait_for_workers(workers, timeout=max(1.0, deadline - time.time()))
        yield cluster
    finally:
        _stop(procs)


# ---------------------------------------------------------------- jobs (top-level: workers import them)
def torch_job(seed: int) -> dict:
    """Float work seeded from its argument, and the thread state the job ran under."""
    import torch

    g = torch.Generator().manual_seed(seed)
    a = torch.randn(200, 200, generator=g, dtype=torch.float32)
    b = torch.tanh(a @ a.T / 14.0) @ a
    return {"values": b.numpy(), "sum": float(b.sum()), "threads": torch.get_num_threads(),
            # products below float32's smallest normal (1.2e-38): 0.0 where denormals are flushed
            "denormal": float((a * 1e-39).abs().sum())}


def slow_job(i: int, marks: str, seconds: float) -> int:
    """Leave ``<marks>/<i>-<pid>`` (which process ran it, every time it ran), sleep, return i * i."""
    Path(marks, f"{i}-{os.getpid()}").touch()
    time.sleep(seconds)
    return i * i


def where_job(name: str) -> tuple[str, int, int]:
    """Write ``name`` relative to the working directory; (that directory, this pid, the pid a pool of
    this job's own ran its job on)."""
    from nodeil.pipeline.pool import JobPool

    Path(name).write_text("written by a cluster job\n")
    with JobPool(2) as pool:
        inner = pool.submit(os.getpid).result()
    return os.getcwd(), os.getpid(), inner
