"""BC, BCO and GAIL: known-answer problems, determinism, checkpoints, and a real-task round trip.

Synthetic tests use a toy task (a TCP pose plus a 3-D object position, two skills) whose expert
is a known linear policy; the round trip collects 2 planner demos of Peg Insertion and runs
every baseline through training, the registry and one closed-loop episode.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from nodeil.config import OptimConfig
from nodeil.data.demos import Demo
from nodeil.methods import load_policy
from nodeil.methods.bc import BCConfig, MLPPolicy, fit_bc
from nodeil.methods.bco import BCOConfig
from nodeil.methods.gail import GAILConfig
from nodeil.methods.policy_env import ActionFrame
from nodeil.methods.regress import CheckpointError
from nodeil.tasks.base import StatePart, Task

FAST = OptimConfig(optimizer="adam", lr=3e-3, lr_schedule="cosine", weight_decay=0.0, batch_size=64, iterations=600,
                   grad_clip=1.0, val_every=100)


class ToyTask(Task):
    name = "toy"
    env_id = "none"
    skills = ("reach", "place")
    segmentation_rule = "distance"
    high_precision = False
    state_parts = (StatePart("tcp_pose", 7, "pose"), StatePart("obj", 3, "pos"),
                   StatePart("gripper_opening", 1, "scalar"))
    quat_refs = {"tcp_pose": np.array([0.0, 1.0, 0.0, 0.0])}
    workspace_low = np.array([-0.5, -0.5, 0.0])
    workspace_high = np.array([0.5, 0.5, 0.5])

    def env_kwargs(self):
        return {}

    def state(self, env):
        raise NotImplementedError("toy task has no simulator")

    def goal(self, x, skill):
        return x[..., 7:10]

    def metrics(self, env):
        raise NotImplementedError("toy task has no simulator")


TOY = ToyTask()
# TCP step = K @ (obj - tcp) + a per-skill bias; K's eigenvalues lie in (0, 1): the TCP converges
K = np.array([[0.15, -0.03, 0.0], [0.03, 0.1, 0.02], [0.0, 0.02, 0.12]])
BIAS = np.array([[0.0, 0.0, 0.01], [0.0, 0.0, -0.01]])


def toy_expert(x: np.ndarray, skill: int) -> np.ndarray:
    tcp = x[:3]
    step = K @ (x[7:10] - tcp) + BIAS[skill]
    return np.concatenate([TOY.normalize_pos(tcp + step), [0.0, 1.0, 0.0, 0.0], [1.0 if skill == 0 else -1.0]])


def toy_step(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The toy 'simulator': the TCP reaches the commanded pose, the fingers move with psi."""
    nxt = x.copy()
    nxt[:3], nxt[3:7] = TOY.denormalize_pos(u[:3]), u[3:7]
    nxt[10] += 0.01 * u[7]
    return nxt


def toy_demos(n: int, T: int = 20, seed: int = 0) -> tuple[list[Demo], list[list[tuple[int, int]]]]:
    rng = np.random.default_rng(seed)
    demos = []
    for i in range(n):
        x = np.concatenate([rng.uniform(-0.3, 0.3, 2), rng.uniform(0.1, 0.4, 1), [0.0, 1.0, 0.0, 0.0],
                            rng.uniform(-0.3, 0.3, 2), rng.uniform(0.1, 0.4, 1), [0.04]])
        xs, us = [x], []
        for t in range(T):
            u = toy_expert(x, int(t >= T // 2))
            x = toy_step(x, u)
            xs.append(x)
            us.append(u)
        demos.append(Demo(seed=i, states=np.stack(xs), actions=np.stack(us)))
    return demos, [[(0, T // 2), (T // 2, T)] for _ in range(n)]


SPLITS = [{"split": 0, "train": list(range(0, 30)), "val": list(range(30, 35)), "test": list(range(35, 40))},
          {"split": 1, "train": list(range(10, 40)), "val": list(range(5, 10)), "test": list(range(0, 5))}]


def _policy_errors(policy, demos, indices) -> tuple[float, float]:
    """Max TCP-target error (m) and gripper agreement of ``policy`` against the toy expert."""
    pos, grip = [], []
    for i in indices:
        for t, x in enumerate(demos[i].states[:-1]):
            k = int(t >= len(demos[i].actions) // 2)
            u, want = policy.act(x, k), toy_expert(x, k)
            pos.append(np.linalg.norm(TOY.denormalize_pos(u[:3]) - TOY.denormalize_pos(want[:3])))
            grip.append(np.sign(u[-1]) == np.sign(want[-1]))
    return float(np.mean(pos)), float(np.mean(grip))


@pytest.fixture(scope="module")
def toy():
    return toy_demos(40)


@pytest.mark.parametrize("frame", ["relative", "absolute"])
def test_bc_recovers_a_known_linear_policy(toy, tmp_path, frame):
    demos, bounds = toy
    cfg = BCConfig(hidden=64, layers=2, action_frame=frame, optim=FAST)
    hist, metrics = fit_bc(TOY, demos, bounds, SPLITS, cfg, 0, tmp_path / "bc.pt")
    assert hist.val_loss[-1] < hist.val_loss[0]
    # the mean expert step is ~2 cm ("do nothing" errs by that much); on test demos the relative
    # policy must land within 25 % of it; the absolute one must only beat holding still: its
    # targets span the whole workspace, so the same standardised regression error is far more
    # metres (measured 8-13 mm at this budget: the reason for the relative frame)
    steps = np.mean([np.linalg.norm(np.diff(d.states[:, :3], axis=0), axis=1).mean() for d in demos])
    for split in SPLITS:
        err, grip = _policy_errors(MLPPolicy(TOY, tmp_path / "bc.pt", split["split"]), demos, split["test"])
        assert err < (0.25 if frame == "relative" else 1.0) * steps, (frame, err, steps)
        assert grip == 1.0


def test_bc_is_deterministic_and_seed_dependent(toy, tmp_path):
    demos, bounds = toy
    cfg = BCConfig(hidden=32, layers=2, input_noise=0.1,
                   optim=OptimConfig(optimizer="adam", iterations=50, val_every=25))
    sd = []
    for name, seed in (("a", 0), ("b", 0), ("c", 1)):
        fit_bc(TOY, demos, bounds, SPLITS, cfg, seed, tmp_path / name / "bc.pt")
        sd.append(torch.load(tmp_path / name / "bc.pt", weights_only=False)["state_dict"])
    assert all(torch.equal(sd[0][k], sd[1][k]) for k in sd[0])
    assert not all(torch.equal(sd[0][k], sd[2][k]) for k in sd[0])


def test_bc_train_list_is_respected(toy, tmp_path):
    """A shorter train list (the data-efficiency sweep) changes the fit and the stored counts."""
    demos, bounds = toy
    cfg = BCConfig(hidden=32, layers=2, optim=OptimConfig(optimizer="adam", iterations=20, val_every=10))
    short = [{**s, "train": s["train"][:5]} for s in SPLITS]
    fit_bc(TOY, demos, bounds, short, cfg, 0, tmp_path / "bc.pt")
    ck = torch.load(tmp_path / "bc.pt", weights_only=False)
    assert ck["n_train"] == [5, 5]


def test_switch_oversample_repeats_exactly_the_gripper_switch_steps(toy):
    from nodeil.methods.bc import member_data

    demos, bounds = toy  # one switch per demo: step T/2 opens -> closes
    plain = member_data(TOY, demos, bounds, [0, 1, 2], [], True)
    over = member_data(TOY, demos, bounds, [0, 1, 2], [], True, switch_oversample=5)
    assert len(over.inputs) == len(plain.inputs) + 3 * 4
    assert (over.targets[len(plain.targets):, -1] == -1.0).all()  # the repeats are the closing steps


def test_bc_checkpoint_round_trip_and_validation(toy, tmp_path):
    demos, bounds = toy
    cfg = BCConfig(hidden=32, layers=2, optim=OptimConfig(optimizer="adam", iterations=30, val_every=10))
    path = tmp_path / "bc" / "bc.pt"
    fit_bc(TOY, demos, bounds, SPLITS, cfg, 0, path)
    a = load_policy("bc", {"bc": path.parent}, TOY, 1)
    b = MLPPolicy(TOY, path, 1)
    x = demos[3].states[4]
    np.testing.assert_array_equal(a.act(x, 0), b.act(x, 0))
    assert a.plan(x, 1).shape == (1, 8) and a.state_std(0).shape == (TOY.state_dim,)
    (path.parent / "bco.pt").write_bytes(path.read_bytes())  # a BC checkpoint where BCO's belongs
    with pytest.raises(CheckpointError, match="expected 'bco_policy'"):
        load_policy("bco", {"bco": path.parent}, TOY, 0)
    other = ToyTask()
    other.name = "toy2"
    with pytest.raises(CheckpointError, match="is for task 'toy'"):
        MLPPolicy(other, path, 0)
    with pytest.raises(CheckpointError, match="missing"):
        MLPPolicy(TOY, tmp_path / "nope.pt", 0)
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="unreadable"):
        MLPPolicy(TOY, tmp_path / "bad.pt", 0)
    with pytest.raises(ValueError, match="not split 7"):
        MLPPolicy(TOY, path, 7)
    with pytest.raises(KeyError, match="no artifact directory"):
        load_policy("bc", {"control": path}, TOY, 0)


def test_bco_core_recovers_a_known_linear_policy(toy):
    """BCO without the simulator: a toy system x' = x with the TCP moved to the commanded target,
    explored with random targets; the inverse model labels the state-only demos, BC on the labels
    must recover the expert (its actions are never read)."""
    from nodeil.methods import bco
    from nodeil.methods.regress import MemberData, fit_regressor

    demos, bounds = toy
    rng = np.random.default_rng(1)
    cfg = BCOConfig(explore_pos_noise=0.06, inverse_hidden=64, inverse_layers=2, inverse_optim=FAST,
                    policy=BCConfig(hidden=64, layers=2, optim=FAST))
    xs, us, xn = [], [], []
    for d in demos[:20]:  # explore from (some) demo start states
        x = d.states[0].copy()
        psi = 1.0
        for _ in range(40):
            u = bco.random_action(TOY, x, psi, cfg, rng)
            psi = float(u[-1])
            nxt = toy_step(x, u)
            xs.append(x)
            us.append(u)
            xn.append(nxt)
            x = nxt
    X, U, XN = map(np.stack, (xs, us, xn))
    data = MemberData(bco.inverse_inputs(X, XN), bco.inverse_targets(TOY, X, U))
    inverse, _ = fit_regressor("inv", [data, data], [data, data], 64, 2, dataclasses.replace(FAST, iterations=1500),
                               0, [7])
    labels = [bco.label_demos(TOY, inverse, e, demos) for e in range(2)]
    errs = bco._label_errors(TOY, demos, SPLITS, labels)
    assert errs["label_pos_error_mm"] < 3.0 and errs["label_gripper_agreement"] == 1.0, errs  # steps: ~20 mm
    model, _ = bco._fit_per_split_labels(TOY, demos, bounds, SPLITS, cfg, 0, labels)
    steps = np.mean([np.linalg.norm(np.diff(d.states[:, :3], axis=0), axis=1).mean() for d in demos])
    for e, split in enumerate(SPLITS):
        pol = bco._MemberPolicy(TOY, model, e, [], True)
        err, _ = _policy_errors(pol, demos, split["test"])
        assert err < 0.4 * steps, (err, steps)  # labels err by ~3 mm, BC on them adds ~3 mm


def test_relative_action_frame_round_trips():
    frame = ActionFrame(TOY, "relative", 0.07, 0.07)
    demos, _ = toy_demos(2)
    x = demos[0].states[0]
    u = np.concatenate([TOY.normalize_pos(x[:3] + [0.02, -0.03, 0.01]), [0.02, 0.999, 0.01, -0.03], [-1.0]])
    u[3:7] /= np.linalg.norm(u[3:7])
    np.testing.assert_allclose(frame.to_u(x, frame.to_a(x, u)), u, atol=2e-3)
    np.testing.assert_allclose(frame.to_u(x, np.zeros(8))[:3], TOY.normalize_pos(x[:3]))  # a = 0: hold the TCP


# ------------------------------------------------------------------------------------ real task
@pytest.fixture(scope="module")
def peg_data(peg):
    from nodeil.data.segment import segment_demo
    from nodeil.experts.collect import collect

    eps, _ = collect(peg, "planner", 2, 12, 400, seed_base=5000)
    demos = [Demo(seed=e.seed, states=e.states, actions=e.actions) for e in eps]
    bounds = [segment_demo(peg, d.states, d.actions, 2e-4, 0.02) for d in demos]
    splits = [{"split": 0, "train": [0, 1], "val": [], "test": []}]
    return demos, bounds, splits


TEST_SEED = 7777  # a reset seed no demo used (evaluation needs only the initial state)


TINY_BCO = BCOConfig(explore_steps=30, explore_episode_steps=15, alpha=1, alpha_steps=10,
                     inverse_hidden=16, inverse_layers=2,
                     inverse_optim=OptimConfig(optimizer="adam", iterations=20, val_every=10),
                     policy=BCConfig(hidden=16, layers=2,
                                     optim=OptimConfig(optimizer="adam", iterations=20, val_every=10)))
TINY_GAIL = GAILConfig(total_timesteps=32, gen_train_timesteps=16, batch_size=16, demo_batch_size=32,
                       n_disc_updates_per_round=1, max_episode_steps=16, hidden=16, layers=1)


def test_real_task_train_evaluate_round_trip(peg, peg_data, tmp_path):
    """Every baseline: tiny-budget fit on 2 Peg Insertion demos -> registry -> one closed-loop episode;
    BCO and GAIL (which explore the simulator) twice with one seed give identical weights."""
    from nodeil.evaluate.rollout import RolloutOptions, evaluate_policy
    from nodeil.methods.bco import fit_bco
    from nodeil.methods.gail import fit_gail

    demos, bounds, splits = peg_data
    art: dict[str, Path] = {m: tmp_path / m for m in ("bc", "bco", "gail")}
    fit_bc(peg, demos, bounds, splits, BCConfig(hidden=16, layers=2, optim=OptimConfig(iterations=20, val_every=10)), 0,
           art["bc"] / "bc.pt")
    _, bco_m = fit_bco(peg, demos, bounds, splits, TINY_BCO, 0, art["bco"] / "bco.pt", 2e-4, 0.02)
    assert bco_m["explore_steps"] == 30 and 0 <= bco_m["label_gripper_agreement"] <= 1
    _, gail_m = fit_gail(peg, demos, bounds, splits, TINY_GAIL, 0, art["gail"] / "gail.pt", 2e-4, 0.02)
    assert gail_m["env_steps_per_split"] == 32
    for method, fit, cfg in (("bco", fit_bco, TINY_BCO), ("gail", fit_gail, TINY_GAIL)):
        again = tmp_path / "again" / f"{method}.pt"
        fit(peg, demos, bounds, splits, cfg, 0, again, 2e-4, 0.02)
        a = torch.load(art[method] / f"{method}.pt", weights_only=False)
        b = torch.load(again, weights_only=False)
        sa = a["state_dict"] if "state_dict" in a else a["members"][0]["state_dict"]
        sb = b["state_dict"] if "state_dict" in b else b["members"][0]["state_dict"]
        assert all(torch.equal(sa[k], sb[k]) for k in sa), method
    opts = RolloutOptions(max_steps=12, settle_tol=2e-4, threshold=0.02, max_tcp_step=0.02)
    for method in art:
        policy = load_policy(method, art, peg, 0)
        x0 = demos[0].states[0]
        u = policy.act(x0, 0)
        assert u.shape == (8,) and np.isfinite(u).all() and abs(np.linalg.norm(u[3:7]) - 1) < 1e-6
        (rec,) = evaluate_policy(peg, policy, [TEST_SEED], opts)
        assert 1 <= rec.length <= 12 and np.isfinite(rec.translation_error_m), (method, rec)


def test_gail_with_sac_runs_a_tiny_budget_end_to_end(peg, peg_data, tmp_path):
    """The paper's GAIL generator (SAC, gail.algo: sac): fit -> checkpoint -> registry -> one episode."""
    from nodeil.evaluate.rollout import RolloutOptions, evaluate_policy
    from nodeil.methods.gail import fit_gail

    demos, bounds, splits = peg_data
    _, m = fit_gail(peg, demos, bounds, splits, dataclasses.replace(TINY_GAIL, algo="sac"), 0,
                    tmp_path / "gail" / "gail.pt", 2e-4, 0.02)
    assert m["env_steps_per_split"] == 32 and m["final_disc_loss"] == m["final_disc_loss"]  # not NaN
    policy = load_policy("gail", {"gail": tmp_path / "gail"}, peg, 0)
    (rec,) = evaluate_policy(peg, policy, [TEST_SEED], RolloutOptions(max_steps=8, settle_tol=2e-4, threshold=0.02))
    assert 1 <= rec.length <= 8 and rec.success in (0.0, 1.0)


@pytest.mark.pipeline  # a pool of worker processes
def test_gail_splits_fitted_side_by_side_give_the_same_checkpoint(peg, peg_data, tmp_path):
    """gail.workers only schedules: two splits fitted by two worker processes give the same
    generators, byte for byte, as one after the other in the stage's own process."""
    from nodeil.methods.gail import fit_gail

    demos, bounds, _ = peg_data
    splits = [{"split": 0, "train": [0, 1], "val": [], "test": []},
              {"split": 1, "train": [1, 0], "val": [], "test": []}]
    for workers in (1, 2):
        fit_gail(peg, demos, bounds, splits, dataclasses.replace(TINY_GAIL, workers=workers), 0,
                 tmp_path / f"w{workers}" / "gail.pt", 2e-4, 0.02)
    one, two = ((tmp_path / f"w{w}" / "gail.pt").read_bytes() for w in (1, 2))
    assert one == two
    ck = torch.load(tmp_path / "w1" / "gail.pt", weights_only=False)
    assert "workers" not in ck["config"]  # how the fit was scheduled is not part of the model
    a, b = (m["state_dict"] for m in ck["members"])
    assert any(not torch.equal(a[k], b[k]) for k in a)  # each split its own seed


@pytest.mark.parametrize("method", __import__("nodeil.methods", fromlist=["method_names"]).method_names())
def test_every_registered_method_fits_loads_and_acts(method, peg, peg_data, tmp_path):
    """The registry's contract, for every method it holds (a new one is tested the moment it
    registers): fit on 2 Peg Insertion demos with the smoke budgets, load split 0 as a Policy, act."""
    from nodeil.methods import Policy, fit_method, get_method
    from nodeil.pipeline.profile import load_profile

    demos, bounds, splits = peg_data
    p = load_profile("smoke")
    fit = fit_method(method, peg, demos, bounds, splits, p, 0, tmp_path / method)
    assert fit.artifacts and all(Path(v).exists() for v in fit.artifacts.values())
    assert fit.history.iteration and np.isfinite(fit.history.train_loss).all()
    assert np.isfinite(fit.metrics["train_seconds"])
    if get_method(method).budget is not None:  # the learning curves' training objective is among the fit's metrics
        assert np.isfinite(fit.metrics[get_method(method).budget.objective])
    policy = get_method(method).load(fit.artifacts, peg, 0)
    assert isinstance(policy, Policy)  # act, plan and state_std (a runtime-checkable Protocol)
    x = demos[0].states[0]
    u, plan = policy.act(x, 0), policy.plan(x, 0)
    # the quaternion need not be unit (Task.env_action normalises it: NODE-IL's plans are not)
    assert u.shape == (8,) and np.isfinite(u).all() and np.linalg.norm(u[3:7]) > 1e-3
    assert plan.ndim == 2 and plan.shape[1] == 8 and np.allclose(plan[0], u, atol=1e-4)
    assert policy.state_std(0).shape == (peg.state_dim,)
    # the MLflow model of the same policy (stage register) acts identically, to the bit
    import mlflow.pyfunc
    import pandas as pd

    from nodeil.pipeline.model_store import save_policy_model, state_columns

    save_policy_model(tmp_path / "model", peg.name, method, fit.artifacts, 0, peg.state_dim, ["nodeil"])
    last = len(peg.skills) - 1
    frame = pd.DataFrame([demos[0].states[0], demos[0].states[-1]], columns=state_columns(peg.state_dim))
    frame["skill"] = [0, last]
    got = mlflow.pyfunc.load_model(str(tmp_path / "model")).predict(frame)
    assert np.array_equal(got, np.stack([u, policy.act(demos[0].states[-1], last)]))


@pytest.mark.parametrize("method", __import__("nodeil.methods", fromlist=["method_names"]).method_names())
def test_every_registered_method_sees_the_goal_variant_of_inputs_goal(method, peg, peg_data, tmp_path):
    """Issue 28: one goal variant for every method. inputs.goal is a key every record reads; a fit
    with inputs.goal = paper gets the task with the paper goal, and the loaded policy (given the task
    as registered, as the evaluating stages and the MLflow model give it) plans with that goal: its
    policy input changes with the variant. The default's checkpoints record no goal (their bytes)."""
    from nodeil.config import to_dict
    from nodeil.methods import fit_method, get_method
    from nodeil.pipeline.profile import load_profile
    from nodeil.registries import params_from_dict

    demos, bounds, splits = peg_data
    record = get_method(method)
    assert "inputs" in record.keys() and any("inputs" in s.reads for s in record.fit_steps()), record.keys()
    smoke = load_profile("smoke")
    p = params_from_dict({**to_dict(smoke), "inputs": {"goal": "paper"}})
    assert p.inputs.goal == "paper" == p.control.goal  # NODE-IL's Control-NODE config follows inputs.goal
    fit = fit_method(method, peg, demos, bounds, splits, p, 0, tmp_path / method)
    policy = record.load(fit.artifacts, peg, 0)
    paper, derived = peg.with_goal("paper"), peg.with_goal("derived")
    assert policy.task.goal_variant == "paper", method
    x = np.stack([d.states[0] for d in demos])
    for k in range(len(peg.skills)):
        np.testing.assert_array_equal(policy.task.goal(x, k), paper.goal(x, k))
    skills = np.zeros(len(x), dtype=int)
    seen = policy.task.policy_observation(x, skills, [], True)
    assert seen.shape != derived.policy_observation(x, skills, [], True).shape or \
        not np.array_equal(seen, derived.policy_observation(x, skills, [], True)), method
