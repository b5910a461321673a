"""Faults with a clear message: a checkpoint that does not match its model, an unwritable MLflow store."""

import numpy as np
import pytest
import torch

from nodeil.config import OptimConfig
from nodeil.data.demos import Demo
from nodeil.data.segment import make_splits
from nodeil.methods.node_il import (
    CheckpointError,
    ControlConfig,
    DynamicsConfig,
    NodeILPolicy,
    fit_dynamics,
    load_dynamics,
)


def _tiny(peg, tmp_path):
    rng = np.random.default_rng(0)
    demos = [Demo(i, np.cumsum(rng.normal(scale=0.01, size=(13, peg.state_dim)), 0), rng.normal(size=(12, 8)))
             for i in range(6)]
    bounds = [[(0, 4), (4, 6), (6, 9), (9, 12)] for _ in demos]  # peg: four skills
    splits = make_splits(6, 2, 0.67, 0.25, 0)
    cfg = DynamicsConfig(hidden=16, augment_dim=2, rollout_horizon=2,
                         optim=OptimConfig(iterations=2, val_every=1, batch_size=4))
    fit_dynamics(peg, demos, bounds, splits, cfg, True, 0, tmp_path / "d.pt")
    return tmp_path / "d.pt"


def test_checkpoint_of_another_kind_or_shape_is_refused(tmp_path, peg):
    path = _tiny(peg, tmp_path)
    with pytest.raises(CheckpointError, match="holds 'dynamic_node', expected 'control_node'"):
        NodeILPolicy(peg, path, 0)
    ck = torch.load(path, weights_only=False)
    ck["config"]["hidden"] = 32  # config says 32 units, weights have 16
    torch.save(ck, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError, match="does not match its model config"):
        load_dynamics(tmp_path / "bad.pt", peg)
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="junk.pt is unreadable"):
        load_dynamics(tmp_path / "junk.pt", peg)
    with pytest.raises(CheckpointError, match="missing"):
        load_dynamics(tmp_path / "absent.pt", peg)


def test_control_refuses_dynamics_trained_on_other_data(tmp_path, peg):
    from nodeil.methods.node_il import fit_control

    path = _tiny(peg, tmp_path)
    rng = np.random.default_rng(5)
    other = [Demo(i, rng.normal(size=(13, peg.state_dim)), rng.normal(size=(12, 8))) for i in range(6)]
    bounds = [[(0, 4), (4, 6), (6, 9), (9, 12)] for _ in other]
    with pytest.raises(CheckpointError, match="trained on other demos"):
        fit_control(peg, other, bounds, make_splits(6, 2, 0.67, 0.25, 0),
                    ControlConfig(hidden=8, horizon=2, optim=OptimConfig(iterations=1)), path, 0, tmp_path / "c.pt")


def test_unwritable_mlflow_store_is_a_clear_error(tmp_path, monkeypatch):
    from nodeil.pipeline.tracking import TrackingError, start_run

    blocker = tmp_path / "not_a_folder"
    blocker.write_text("")  # even root cannot create a database inside a regular file
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{blocker / 'mlflow.db'}")
    with pytest.raises(TrackingError, match="not writable"):
        with start_run("t", "s", {}, "h"):
            pass


def test_empty_mlflow_db_and_absent_server_are_clear_errors(tmp_path, monkeypatch):
    from nodeil.pipeline.tracking import TrackingError, start_run

    (tmp_path / "mlflow.db").write_bytes(b"")
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    with pytest.raises(TrackingError, match="is empty"):
        with start_run("t", "s", {}, "h"):
            pass
    assert (tmp_path / "mlflow.db").stat().st_size == 0  # left as it was
    # discard port, nothing listens: our check answers before MLflow's own HTTP retries (~260 s) start
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://127.0.0.1:9")
    with pytest.raises(TrackingError, match="no MLflow server answers at http://127.0.0.1:9"):
        with start_run("t", "s", {}, "h"):
            pass


class _RunsCode:
    """Unpickling this calls os.system: what a crafted .pt does under weights_only=False."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        import os

        return os.system, (f"touch {self.marker}",)


@pytest.mark.parametrize("loader", ["node_il", "baseline", "resume"])
def test_a_checkpoint_that_runs_code_is_refused_without_running_it(tmp_path, loader):
    from nodeil.methods import regress
    from nodeil.methods.node_il import load_checkpoint
    from nodeil.train.loop import fit

    marker = tmp_path / "pwned"
    ck = tmp_path / "evil.pt"
    torch.save({"kind": "control_node", "task": "peg_insertion", "state_dim": 1, "state_dict": {},
                "payload": _RunsCode(marker)}, ck)
    if loader == "node_il":
        with pytest.raises(CheckpointError, match="evil.pt"):
            load_checkpoint(ck, "control_node")
    elif loader == "baseline":
        with pytest.raises(regress.CheckpointError, match="evil.pt"):
            regress.load_checkpoint(ck, "control_node", "peg_insertion", 1)
    else:  # an untracked resume file is loaded before its fingerprint is checked: it must start afresh
        model = torch.nn.Linear(2, 1)
        cfg = OptimConfig(iterations=2, val_every=1, batch_size=1)
        fit("t", model, lambda g: model(torch.ones(1, 2)).pow(2).sum().reshape(1),
            lambda: model(torch.ones(1, 2)).pow(2).sum().reshape(1), cfg, 0, ck)
    assert not marker.exists()


def test_checkpoint_with_numpy_arrays_round_trips(tmp_path):
    from nodeil.methods import regress

    payload = {"task": "peg_insertion", "state_dim": 3, "state_std": np.array([1.0, 2.0, 3.0]),
               "counts": np.arange(4, dtype=np.int64), "flag": np.bool_(True), "scale": np.float32(0.5),
               "state_dict": {"w": torch.ones(2)}, "members": [(0, 1)], "config": {"lr": 1e-3, "frame": "relative"}}
    regress.save_checkpoint(tmp_path / "ok.pt", "bc_policy", payload)
    ck = regress.load_checkpoint(tmp_path / "ok.pt", "bc_policy", "peg_insertion", 3)
    np.testing.assert_array_equal(ck["state_std"], payload["state_std"])
    assert ck["counts"].dtype == np.int64 and ck["flag"] and ck["scale"] == np.float32(0.5)
    assert torch.equal(ck["state_dict"]["w"], torch.ones(2)) and ck["members"] == [(0, 1)]


_STOPPABLE_STAGE = """
import sys, time
from pathlib import Path
from nodeil.pipeline.pool import JobPool
from nodeil.pipeline.io import atomic_path
from nodeil.pipeline.signals import install_stop_handlers
from nodeil.pipeline.tracking import start_run

install_stop_handlers()
out = Path(sys.argv[1])
with start_run("peg_insertion", "stoptest", {}, "h") as run:
    print("RUN", run.run_id, flush=True)
    with JobPool(2) as pool:
        job = pool.submit(time.sleep, 600)
        with atomic_path(out) as tmp:
            tmp.write_text("half-written")
            print("READY", flush=True)
            job.result()
"""


def _children(pid: int) -> set[int]:
    from pathlib import Path

    kids: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        kids |= {int(c) for c in (task / "children").read_text().split()}
    return kids


@pytest.mark.pipeline  # a stage process and its pool's workers
@pytest.mark.parametrize("how", ["sigterm_to_stage", "parent_killed"])
def test_a_stopped_stage_ends_its_workers_and_mlflow_run_and_writes_nothing(tmp_path, monkeypatch, how):
    """SIGTERM to a stage (or SIGKILL to the process that started it, as when dvc dies): the worker
    processes end, the MLflow run is KILLED, the half-written output never appears."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    env = {**os.environ, "MLFLOW_TRACKING_URI": uri, "MLFLOW_DISABLE_TELEMETRY": "true"}
    (tmp_path / "stage.py").write_text(_STOPPABLE_STAGE)
    out = tmp_path / "out.txt"
    cmd = [sys.executable, str(tmp_path / "stage.py"), str(out)]
    if how == "parent_killed":  # a shell that does not exec its child stands in for dvc
        cmd = ["bash", "-c", " ".join(cmd) + "; true"]
    parent = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, env=env)
    run_id = parent.stdout.readline().split()[1]
    assert parent.stdout.readline().strip() == "READY"
    stage = parent.pid if how == "sigterm_to_stage" else next(iter(_children(parent.pid)))
    deadline = time.time() + 60
    while not _children(stage) and time.time() < deadline:  # the pool's worker processes
        time.sleep(0.2)
    workers = _children(stage)
    assert workers
    if how == "sigterm_to_stage":
        parent.send_signal(signal.SIGTERM)
    else:
        parent.kill()
    deadline = time.time() + 60
    while time.time() < deadline and any(os.path.exists(f"/proc/{p}") and
                                         "Z" not in open(f"/proc/{p}/stat").read().split()[2]
                                         for p in {stage, *workers}):
        time.sleep(0.2)
    parent.wait(timeout=10)
    alive = [p for p in {stage, *workers} if os.path.exists(f"/proc/{p}")
             and "Z" not in open(f"/proc/{p}/stat").read().split()[2]]
    assert not alive, f"still running: {alive}"
    assert not out.exists() and not list(tmp_path.glob(".out.txt.*"))
    assert MlflowClient(uri).get_run(run_id).info.status == "KILLED"


def test_a_truncated_mlflow_db_names_the_file_and_the_remedy(tmp_path, monkeypatch):
    from nodeil.pipeline.tracking import TrackingError, start_run

    db = tmp_path / "mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{db}")
    with start_run("t", "s", {}, "h"):
        pass
    db.write_bytes(db.read_bytes()[: db.stat().st_size // 3])  # a copy cut short
    with pytest.raises(TrackingError, match=rf"MLflow store {db} is damaged .*mv {db} {db}.broken"):
        with start_run("t", "s", {}, "h"):
            pass


def test_an_experiments_parent_run_ends_with_its_last_stage(tmp_path, monkeypatch):
    """`dvc exp run` (DVC_EXP_NAME) gets a parent run made by its first stage; nothing closes it after
    the last stage, so each stage ends it with its own status: never RUNNING after the experiment,
    KILLED after a stage stopped by SIGTERM / Ctrl-C (dvc queue kill)."""
    from mlflow.tracking import MlflowClient

    from nodeil.pipeline.tracking import start_run

    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    monkeypatch.setenv("DVC_EXP_NAME", "exp-test")
    monkeypatch.delenv("NODEIL_PARENT_RUN", raising=False)
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")

    def parent_status() -> str:
        runs = client.search_runs([client.get_experiment_by_name("nodeil").experiment_id],
                                  "tags.nodeil_parent = 'dvc exp exp-test'")
        assert len(runs) == 1
        return runs[0].info.status

    with start_run("t", "a", {}, "h"):
        assert parent_status() == "RUNNING"
    assert parent_status() == "FINISHED"
    with start_run("t", "b", {}, "h"):
        assert parent_status() == "RUNNING"
    assert parent_status() == "FINISHED"
    with pytest.raises(KeyboardInterrupt):
        with start_run("t", "c", {}, "h"):
            raise KeyboardInterrupt
    assert parent_status() == "KILLED"


def test_serve_refuses_an_address_clearly():
    from nodeil.pipeline.tracking import _cli

    with pytest.raises(SystemExit, match="takes a port number, got '0.0.0.0:5078'.*127.0.0.1 only"):
        _cli(["serve", "0.0.0.0:5078"])


def test_a_stage_started_outside_the_repo_refuses_and_writes_nothing(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-m", "stages.segment", "--task", "peg_insertion", "--params",
                        str(repo / "params.yaml")], cwd=tmp_path, capture_output=True, text=True,
                       env={**__import__("os").environ, "PYTHONPATH": str(repo)})
    assert r.returncode == 2 and "runs from the repository root" in r.stderr, r.stderr[-2000:]
    assert list(tmp_path.iterdir()) == []


def test_a_zero_filled_checkpoint_is_not_a_checkpoint_and_no_advice_to_run_its_code(tmp_path):
    from nodeil.pipeline.io import NotACheckpointError, load_torch

    path = tmp_path / "control_node.pt"
    path.write_bytes(b"\0" * 4096)
    with pytest.raises(NotACheckpointError, match="is not a checkpoint") as e:
        load_torch(path)
    assert "weights_only" not in str(e.value)


def test_a_full_disk_fails_naming_the_folder_and_leaves_no_temporary(tmp_path, monkeypatch):
    """The demos file is written by one Python write (HDF5's own writes on a full disk crashed the
    process and left the temporary); ENOSPC there is one clear error, and nothing is left behind."""
    import errno
    from pathlib import Path

    import numpy as np

    from nodeil.data.demos import save_demos
    from nodeil.pipeline.io import DiskFullError, ensure_free_space
    from nodeil.tasks import get_task
    from nodeil.tasks.base import Episode

    task = get_task("peg_insertion")
    ep = Episode(seed=1, states=np.zeros((4, task.state_dim)), actions=np.zeros((3, 8)), success=True)
    real = Path.write_bytes

    def full(self, data):
        if self.name == "trajectory.h5":
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", full)
    with pytest.raises(DiskFullError, match=rf"no space left on the disk of {tmp_path} writing demos \(\d+ MiB free\)"):
        save_demos(tmp_path / "demos", task, [ep], task.env_id, 10, "feedback")
    assert list(tmp_path.iterdir()) == []  # no demos folder, no .demos.*.tmp
    monkeypatch.setattr(Path, "write_bytes", real)
    save_demos(tmp_path / "demos", task, [ep], task.env_id, 10, "feedback")  # and the same call works with space
    assert (tmp_path / "demos" / "trajectory.h5").stat().st_size > 0
    with pytest.raises(DiskFullError, match=r"the demos stage needs about \d+ MiB on the disk of .* MiB free"):
        ensure_free_space(tmp_path, 1 << 62, "the demos stage")
