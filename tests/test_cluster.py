"""JobPool on a real Dask cluster (NODEIL_SCHEDULER, nodeil.pipeline.cluster): a scheduler and two single-thread
workers on 127.0.0.1 (tests/dask_cluster.py). Jobs give byte-identical results to the process pool's,
run on one torch thread with flushed denormals in the stage's folder, survive a worker killed under
them, and a wrong address fails in seconds naming it. No mocks: every job crosses the network."""

import dataclasses
import os
import pickle
import re
import signal
import socket
import subprocess
import sys
import time

import pytest
from dask_cluster import local_cluster, slow_job, torch_job, where_job

from nodeil.pipeline.cluster import SCHEDULER_ENV, ClusterJobError, SchedulerUnreachable
from nodeil.pipeline.pool import JobPool

pytestmark = [pytest.mark.cluster, pytest.mark.pipeline]  # scheduler and worker processes


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    with local_cluster(tmp_path_factory.mktemp("dask")) as c:
        yield c


def _leaves(obj, path: str = "") -> list[tuple[str, bytes]]:
    """Every value in ``obj`` (dicts, sequences, dataclasses) as (its path, its pickle): bytes of
    each value, where one pickle of the whole would also compare which equal strings are one object."""
    if dataclasses.is_dataclass(obj):
        obj = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return [leaf for k, v in obj.items() for leaf in _leaves(v, f"{path}.{k}")]
    if isinstance(obj, list | tuple):
        return [leaf for i, v in enumerate(obj) for leaf in _leaves(v, f"{path}[{i}]")]
    return [(path, pickle.dumps(obj))]


def _batch() -> list:
    """Three seeded float jobs and one real simulator job (two 30-step feedback-expert episodes of
    Peg Insertion with action noise: seeded from the arguments) on one pool."""
    from nodeil.experts.collect import feedback_episodes

    with JobPool(2) as pool:
        jobs = [pool.submit(torch_job, s) for s in (0, 1, 2)]
        jobs.append(pool.submit(feedback_episodes, "peg_insertion", [5000, 5001], 30, 0.0025, 0))
        return [j.result() for j in jobs]


def test_jobs_on_the_cluster_equal_the_process_pools_byte_for_byte(cluster, monkeypatch):
    monkeypatch.delenv(SCHEDULER_ENV, raising=False)
    local = _batch()
    monkeypatch.setenv(SCHEDULER_ENV, cluster.address)
    remote = _batch()
    assert {"torch_job", "feedback_episodes"} <= cluster.task_prefixes()  # they did run on the cluster
    assert _leaves(remote) == _leaves(local)
    # what a process-pool worker's _worker_init sets, also on the cluster: one thread, denormals flushed
    assert [r["threads"] for r in remote[:3]] == [1, 1, 1] and [r["denormal"] for r in remote[:3]] == [0.0] * 3
    episodes = remote[3]
    assert [e.seed for e in episodes] == [5000, 5001] and all(len(e.actions) == 30 for e in episodes)
    assert not (episodes[0].states == episodes[1].states).all()  # two seeds, two episodes


def test_a_job_runs_in_the_stages_folder_and_its_own_pools_inline(cluster, monkeypatch, tmp_path):
    """Stages write relative paths (artifacts/<task>/...): a job writes where the stage runs. A pool
    the job opens (the sweep's GAIL fit) runs inline on its worker (a daemon: no process pool)."""
    monkeypatch.setenv(SCHEDULER_ENV, cluster.address)
    monkeypatch.chdir(tmp_path)
    with JobPool(2) as pool:
        cwd, pid, inner = pool.submit(where_job, "written.txt").result()
    assert os.path.realpath(cwd) == os.path.realpath(tmp_path)
    assert (tmp_path / "written.txt").read_text() == "written by a cluster job\n"
    assert pid in cluster.worker_pids().values() and inner == pid


def test_a_worker_with_other_code_refuses_the_job(cluster, monkeypatch):
    monkeypatch.setenv(SCHEDULER_ENV, cluster.address)
    with pytest.raises(RuntimeError, match=r"imported other nodeil code .* restart the workers"):
        with JobPool(2) as pool:
            pool.cluster.code = "0" * 64  # as if this checkout had edits the workers never imported
            pool.submit(os.getpid).result()


def test_a_jobs_own_error_reaches_the_stage_as_it_is(cluster, monkeypatch):
    """A job's OSError (a missing checkpoint) is the job's, not a lost cluster's: raised unchanged."""
    monkeypatch.setenv(SCHEDULER_ENV, cluster.address)
    with pytest.raises(FileNotFoundError, match="no-such-checkpoint"):
        with JobPool(2) as pool:
            pool.submit(open, "/nonexistent/no-such-checkpoint.pt").result()


def test_an_unreachable_scheduler_fails_in_seconds_naming_the_address(monkeypatch):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    monkeypatch.setenv(SCHEDULER_ENV, address)
    t0 = time.monotonic()
    with pytest.raises(SchedulerUnreachable, match=re.escape(address)) as e:
        with JobPool(2):
            pass
    assert time.monotonic() - t0 < 15
    assert "dask scheduler" in str(e.value) and f"unset {SCHEDULER_ENV}" in str(e.value)


def test_without_the_variable_distributed_is_never_imported():
    code = ("import sys\nfrom nodeil.pipeline.pool import JobPool\nwith JobPool(1) as pool:\n"
            "    assert pool.submit(abs, -3).result() == 3\n"
            "assert 'distributed' not in sys.modules, 'distributed imported'\n")
    env = {k: v for k, v in os.environ.items() if k != SCHEDULER_ENV}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]


def test_a_worker_killed_mid_job_has_the_job_rerun_elsewhere(cluster, monkeypatch, tmp_path):
    """SIGKILL the process running a job: the scheduler reruns it (allowed-failures) and every
    result arrives, right. The killed worker's nanny starts a new one, waited for."""
    monkeypatch.setenv(SCHEDULER_ENV, cluster.address)
    marks = tmp_path / "marks"
    marks.mkdir()
    with JobPool(2) as pool:
        jobs = [pool.submit(slow_job, i, str(marks), 3.0) for i in range(4)]
        deadline = time.time() + 60
        while not any(marks.iterdir()) and time.time() < deadline:
            time.sleep(0.05)
        first = next(marks.iterdir()).name
        victim, pid = map(int, first.split("-"))
        assert pid in cluster.worker_pids().values()
        os.kill(pid, signal.SIGKILL)
        results = [j.result() for j in jobs]
    assert results == [0, 1, 4, 9]
    runs = sorted(m.name for m in marks.iterdir() if m.name.startswith(f"{victim}-"))
    assert len(runs) == 2 and first in runs, runs  # the killed job ran again, in another process
    with cluster.client() as c:
        c.wait_for_workers(2, timeout=120)


def test_a_lost_scheduler_fails_the_waiting_stage_at_once_naming_it(cluster, monkeypatch, tmp_path):
    """Last here (it ends the module's cluster): the scheduler killed under a running job."""
    monkeypatch.setenv(SCHEDULER_ENV, cluster.address)
    marks = tmp_path / "marks"
    marks.mkdir()
    with pytest.raises(ClusterJobError, match=re.escape(cluster.address) + ".*restart the scheduler"):
        with JobPool(2) as pool:
            job = pool.submit(slow_job, 0, str(marks), 60.0)
            deadline = time.time() + 60
            while not any(marks.iterdir()) and time.time() < deadline:
                time.sleep(0.05)
            os.killpg(cluster.procs[0].pid, signal.SIGKILL)
            t0 = time.monotonic()
            try:
                job.result()
            finally:
                assert time.monotonic() - t0 < 30
