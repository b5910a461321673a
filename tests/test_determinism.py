"""Same seed, same data -> bit-identical models and metrics (CPU); a different seed differs."""

import dataclasses

import numpy as np
import torch
from synthetic_demos import random_walk_demos

from nodeil.config import OptimConfig
from nodeil.methods.node_il import ControlConfig, DynamicsConfig, NodeILPolicy, fit_control, fit_dynamics


def _demos(peg, n=6, T=12):
    return random_walk_demos(peg, n, T, (4, 6, 9))


def _fit(peg, tmp_path, seed):
    demos, bounds, splits = _demos(peg)
    opt = OptimConfig(iterations=8, val_every=4, batch_size=4, lr_schedule="cosine", grad_clip=1.0)
    dcfg = DynamicsConfig(hidden=16, augment_dim=2, rollout_horizon=3, optim=opt)
    ccfg = ControlConfig(hidden=16, augment_dim=2, horizon=3, optim=opt)
    _, dm = fit_dynamics(peg, demos, bounds, splits, dcfg, True, seed, tmp_path / f"d{seed}.pt")
    _, cm = fit_control(peg, demos, bounds, splits, ccfg, tmp_path / f"d{seed}.pt", seed, tmp_path / f"c{seed}.pt")
    pol = NodeILPolicy(peg, tmp_path / f"c{seed}.pt", split=1)
    u = pol.act(demos[0].states[0], 2)
    dm.pop("train_seconds"), cm.pop("train_seconds")
    return dm, cm, u, torch.load(tmp_path / f"c{seed}.pt", weights_only=False)["state_dict"]


def test_same_seed_identical_different_seed_differs(tmp_path, peg):
    a, b, c = _fit(peg, tmp_path / "a", 0), _fit(peg, tmp_path / "b", 0), _fit(peg, tmp_path / "c", 1)
    assert a[0] == b[0] and a[1] == b[1]
    np.testing.assert_array_equal(a[2], b[2])
    for k in a[3]:
        assert torch.equal(a[3][k], b[3][k]), k
    assert not np.array_equal(a[2], c[2])


def test_policy_single_member_view_equals_the_ensemble(tmp_path, peg):
    *_, sd = _fit(peg, tmp_path, 0)
    pol = NodeILPolicy(peg, tmp_path / "c0.pt", split=1)
    x = _demos(peg)[0][2].states[3]
    for skill in range(len(peg.skills)):
        e = pol.index[skill]
        xt = torch.tensor(x, dtype=torch.float32).expand(pol.model.encode.weight.shape[0], 1, -1).contiguous()
        g = torch.stack([peg.goal(xt[i], skill) for i in range(xt.shape[0])])
        with torch.no_grad():
            cf = pol.model(pol.feat.state(xt) * pol.mask, pol.feat.goal(g, xt), steps=1)
            full = pol.feat.control_to_action(cf, xt)[e, 0, 0].double().numpy()
        np.testing.assert_allclose(pol.act(x, skill), full, rtol=1e-5, atol=1e-6)


def test_nan_loss_stops_training_with_a_clear_message(tmp_path, peg):
    demos, bounds, splits = _demos(peg)
    for d in demos:  # a corrupt value that slipped past loading
        d.states[2, 0] = np.inf
    import pytest

    cfg = DynamicsConfig(hidden=8, augment_dim=1, rollout_horizon=2,
                         optim=dataclasses.replace(OptimConfig(), iterations=3, val_every=1, batch_size=64))
    with pytest.raises(FloatingPointError, match=r"\[dynamics\] non-finite"):
        fit_dynamics(peg, demos, bounds, splits, cfg, True, 0, tmp_path / "d.pt")
    assert not (tmp_path / "d.pt").exists()


def test_hidden_state_parts_do_not_reach_the_policy_and_plan_starts_with_act(tmp_path, peg):
    demos, bounds, splits = _demos(peg)
    opt = OptimConfig(iterations=4, val_every=2, batch_size=4)
    dcfg = DynamicsConfig(hidden=16, augment_dim=2, rollout_horizon=3, optim=opt)
    ccfg = ControlConfig(hidden=16, augment_dim=2, horizon=3, optim=opt, hidden_state_parts=["tcp_velocity"])
    fit_dynamics(peg, demos, bounds, splits, dcfg, True, 0, tmp_path / "d.pt")
    fit_control(peg, demos, bounds, splits, ccfg, tmp_path / "d.pt", 0, tmp_path / "c.pt")
    pol = NodeILPolicy(peg, tmp_path / "c.pt", split=0)
    x = demos[0].states[2].copy()
    x2 = x.copy()
    x2[peg.part_slice("tcp_velocity")] += 0.5
    np.testing.assert_array_equal(pol.act(x, 0), pol.act(x2, 0))
    x3 = x.copy()
    x3[peg.part_slice("peg_pose")][:3] += 0.05  # a visible part does change the action
    assert not np.array_equal(pol.act(x, 0), pol.act(x3, 0))
    plan = pol.plan(x, 1)
    assert plan.shape == (3, 8)
    np.testing.assert_allclose(plan[0], pol.act(x, 1), rtol=1e-5, atol=1e-6)
