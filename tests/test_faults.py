"""Faults with a clear message: a checkpoint that does not match its model, an unwritable MLflow store."""

import numpy as np
import pytest
import torch

from nodeil.config import ControlConfig, DynamicsConfig, OptimConfig
from nodeil.data.demos import Demo
from nodeil.data.segment import make_splits
from nodeil.methods.node_il import CheckpointError, NodeILPolicy, fit_dynamics, load_dynamics


def _tiny(peg, tmp_path):
    rng = np.random.default_rng(0)
    demos = [Demo(i, np.cumsum(rng.normal(scale=0.01, size=(13, peg.state_dim)), 0), rng.normal(size=(12, 8)))
             for i in range(6)]
    bounds = [[(0, 4), (4, 6), (6, 9), (9, 12)] for _ in demos]  # peg: four skills
    splits = make_splits(6, 2, 0.67, 0.25, 0)
    cfg = DynamicsConfig(hidden=16, augment_dim=2, rollout_horizon=2, optim=OptimConfig(iterations=2, val_every=1, batch_size=4))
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
    from nodeil.tracking import TrackingError, start_run

    blocker = tmp_path / "not_a_folder"
    blocker.write_text("")  # even root cannot create a database inside a regular file
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{blocker / 'mlflow.db'}")
    with pytest.raises(TrackingError, match="not writable"):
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
