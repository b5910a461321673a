"""What a policy sees, declared once (Task.policy_observation): the state without its hidden parts,
the skill's goal g in the action's frame, the skill one-hot. NODE-IL's Control-NODE gets (x, g);
these tests hold BC, BCO and GAIL to the same inputs, numerically, without a simulator.

Oracles: the goal in the relative frame is g with its position slots minus the TCP position,
written out by hand here and compared with Task.policy_observation and with NODE-IL's own feature
map (EnsembleFeatures.goal, unstandardised) on random states of every registered task.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from test_baselines import SPLITS, TOY, ToyTask, toy_demos

from nodeil.config import OptimConfig
from nodeil.data.features import EnsembleFeatures, MemberStats
from nodeil.methods.bc import BCConfig, MLPPolicy, fit_bc, fit_policy, member_data, policy_payload
from nodeil.methods.regress import CheckpointError, save_checkpoint
from nodeil.tasks import get_task, task_names
from nodeil.tasks.base import Task


def random_states(task: Task, n: int, seed: int) -> np.ndarray:
    """(n, D) random states, every pose part's quaternion unit (Kits Assembling's goal rotates by it)."""
    x = np.random.default_rng(seed).normal(size=(n, task.state_dim))
    for name, _, kind in task.state_layout():
        if kind == "pose":
            q = x[:, task.part_slice(name)][:, 3:7]
            x[:, task.part_slice(name).start + 3: task.part_slice(name).start + 7] = q / np.linalg.norm(q, axis=1,
                                                                                                          keepdims=True)
    return x


def hand_goal(task: Task, x: np.ndarray, skill: int, relative: bool) -> np.ndarray:
    """The oracle: g, its first three slots minus the TCP position in the relative frame."""
    g = np.array(task.goal(x, skill), dtype=np.float64)
    if relative:
        g[:, :3] -= x[:, task.part_slice("tcp_pose")][:, :3]
    return g


@pytest.mark.parametrize("name", task_names())
@pytest.mark.parametrize("relative", [True, False])
def test_policy_observation_goal_is_node_ils_goal(name, relative):
    task = get_task(name)
    K, G = len(task.skills), task.goal_dim
    x = random_states(task, 40, 0)
    skills = np.arange(40) % K  # every skill, interleaved: the per-skill grouping must put rows back in place
    hidden = ["tcp_velocity"] if any(p.name == "tcp_velocity" for p in task.state_parts) else []
    dims = task.policy_dims(hidden)
    obs = task.policy_observation(x, skills, hidden, relative)
    assert obs.dtype == np.float64 and obs.shape == (40, len(dims) + G + K) == (40, task.policy_observation_dim(hidden))
    if hidden:
        assert len(dims) == task.state_dim - (task.part_slice("tcp_velocity").stop
                                              - task.part_slice("tcp_velocity").start)
    np.testing.assert_array_equal(obs[:, : len(dims)], x[:, dims])
    np.testing.assert_array_equal(obs[:, len(dims) + G:], np.eye(K)[skills])
    goal = obs[:, len(dims): len(dims) + G]
    for k in range(K):
        rows = skills == k
        np.testing.assert_allclose(goal[rows], hand_goal(task, x[rows], k, relative), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(goal[rows], task.policy_goal(x[rows], k, relative))
        # NODE-IL's Control-NODE input: EnsembleFeatures.goal with mean_g = 0, std_g = 1 is the raw
        # goal in the frame, on float32 tensors (its features are float32)
        stats = MemberStats.fit(task, k, x[rows], np.zeros((int(rows.sum()), 8)), relative)
        stats = dataclasses.replace(stats, mean_g=np.zeros(G), std_g=np.ones(G))
        feat = EnsembleFeatures(task, [stats], relative)
        xt = torch.tensor(x[rows], dtype=torch.float32)[None]
        got = feat.goal(task.goal(xt, k), xt)[0].double().numpy()
        np.testing.assert_allclose(got, goal[rows], rtol=1e-5, atol=1e-5)
        # and NODE-IL standardises exactly the same goals (its train statistics)
        fitted = MemberStats.fit(task, k, x[rows], np.zeros((int(rows.sum()), 8)), relative)
        np.testing.assert_allclose(fitted.mean_g, goal[rows].mean(0), rtol=1e-12, atol=1e-12)
    assert task.policy_observation(x[:0], skills[:0], hidden, relative).shape == (0, len(dims) + G + K)


def test_policy_observation_refuses_bad_skills_and_shapes():
    x = random_states(TOY, 3, 1)
    with pytest.raises(ValueError, match="skills must lie in 0..1"):
        TOY.policy_observation(x, np.array([0, 2, 1]), [], True)
    with pytest.raises(ValueError, match="skills must lie"):
        TOY.policy_observation(x, np.array([0, -1, 1]), [], True)  # -1 would silently index the last one-hot row
    with pytest.raises(ValueError, match="needs x"):
        TOY.policy_observation(x[0], np.array([0]), [], True)


# ---------------------------------------------------------------------------------------- BC
#: the object hidden from the state columns: it reaches the policy through the goal alone
TINY = BCConfig(hidden=32, layers=2, hidden_state_parts=["obj"],
                optim=OptimConfig(optimizer="adam", iterations=30, val_every=10))


def test_bc_training_inputs_hold_the_goal(toy_data):
    demos, bounds = toy_data
    data = member_data(TOY, demos, bounds, [0, 1], ["gripper_opening"], True)
    T = len(demos[0].actions)
    kept = TOY.state_dim - 1  # the gripper opening hidden
    assert data.inputs.shape == (2 * T, kept + TOY.goal_dim + len(TOY.skills)) == (2 * T, 10 + 3 + 2)
    x = np.concatenate([demos[i].states[:-1] for i in (0, 1)])
    np.testing.assert_allclose(data.inputs[:, kept: kept + 3], x[:, 7:10] - x[:, :3], atol=1e-15)  # obj - TCP
    absolute = member_data(TOY, demos, bounds, [0, 1], ["gripper_opening"], False)
    np.testing.assert_array_equal(absolute.inputs[:, kept: kept + 3], x[:, 7:10])


def test_bc_policy_acts_on_the_goal_and_round_trips(toy_data, tmp_path):
    """Saved and loaded, the policy acts exactly as the fitted network on the declared observation;
    moving only the goal moves the action (the goal is an input, not a dropped column)."""
    from nodeil.methods.bco import _MemberPolicy

    demos, bounds = toy_data
    model, _ = fit_policy(TOY, demos, bounds, SPLITS, TINY, 0)
    path = tmp_path / "bc.pt"
    save_checkpoint(path, "bc_policy", policy_payload(TOY, model, TINY, demos, SPLITS))
    assert torch.load(path, weights_only=False)["model"]["d_in"] == TOY.policy_observation_dim(["obj"]) == 8 + 3 + 2
    x = demos[3].states[4]
    for e, split in enumerate(SPLITS):
        loaded, fresh = MLPPolicy(TOY, path, split["split"]), _MemberPolicy(TOY, model, e, ["obj"], True)
        for k in range(len(TOY.skills)):
            np.testing.assert_array_equal(loaded.act(x, k), fresh.act(x, k))
        moved = x.copy()
        moved[7:10] += 0.05  # the object (the toy's goal, hidden from the state columns) moves
        assert not np.allclose(loaded.act(moved, 0), loaded.act(x, 0))
    fit_bc(TOY, demos, bounds, SPLITS, TINY, 0, tmp_path / "again" / "bc.pt")  # the stage's path writes the same
    np.testing.assert_array_equal(MLPPolicy(TOY, tmp_path / "again" / "bc.pt", 0).act(x, 1),
                                  MLPPolicy(TOY, path, 0).act(x, 1))


def test_bc_refuses_a_checkpoint_without_the_goal(toy_data, tmp_path, monkeypatch):
    """A checkpoint trained on the old inputs (state + skill one-hot) must not load: it would
    rebuild from its own shapes and fail only at the first act()."""
    import nodeil.methods.bc as bc

    demos, bounds = toy_data

    def old_inputs(task, x, skills, hidden_parts, relative):
        return np.concatenate([x[:, task.policy_dims(hidden_parts)], np.eye(len(task.skills))[skills]], axis=1)

    monkeypatch.setattr(bc, "policy_inputs", old_inputs)
    fit_bc(TOY, demos, bounds, SPLITS, TINY, 0, tmp_path / "bc.pt")
    monkeypatch.undo()
    with pytest.raises(CheckpointError, match=r"takes 10 inputs.*has 13; rerun the stage"):
        MLPPolicy(TOY, tmp_path / "bc.pt", 0)


# -------------------------------------------------------------------------------------- GAIL
class _StubEnv:
    """No simulator: PolicyEnv's constructor only keeps the env."""

    def close(self) -> None:
        pass


class StubTask(ToyTask):
    def make_env(self, control_mode, max_episode_steps, render=False, reward_mode="none"):
        return _StubEnv()


def test_gail_observation_holds_the_goal(toy_data, tmp_path):
    from stable_baselines3.ppo.policies import MlpPolicy

    from nodeil.methods.gail import CHECKPOINT, GAILConfig, GAILPolicy, _frame, expert_arrays, observe
    from nodeil.methods.policy_env import PolicyEnv, observation_stats, observation_width

    task = StubTask()
    demos, bounds = toy_data
    cfg = GAILConfig(hidden=16, layers=1)
    D, G, K = task.state_dim, task.goal_dim, len(task.skills)
    width = D + G + K
    assert observation_width(task) == width == 11 + 3 + 2
    mean, std = observation_stats(task, demos, bounds, SPLITS[0]["train"], True)
    assert mean.shape == std.shape == (D + G,)
    env = PolicyEnv(task, [0], 10, mean, std, _frame(task, cfg), 2e-4, 0.02, goal_relative=True)
    assert env.observation_space.shape == (width,)
    x = demos[0].states[3]
    obs = env.observe(x, 1)
    np.testing.assert_array_equal(obs, observe(task, x, 1, True, mean, std))
    np.testing.assert_allclose(obs[D: D + G] * std[D:] + mean[D:], x[7:10] - x[:3], atol=1e-5)  # obj - TCP
    np.testing.assert_array_equal(obs[D + G:], [0.0, 1.0])
    with pytest.raises(ValueError, match=r"must be \(14,\)"):
        PolicyEnv(task, [0], 10, mean[:D], std[:D], _frame(task, cfg), 2e-4, 0.02)
    exp = expert_arrays(task, demos, bounds, [0, 1], _frame(task, cfg), True, mean, std)
    assert exp["obs"].shape == exp["next_obs"].shape == (2 * len(demos[0].actions), width)
    np.testing.assert_array_equal(exp["obs"][3], observe(task, demos[0].states[3], 0, True, mean, std))

    # a generator over that observation loads as GAILPolicy; an old one (state + one-hot) is refused
    net = MlpPolicy(env.observation_space, env.action_space, lambda _: 0.0, net_arch=[16])
    config = {k: v for k, v in dataclasses.asdict(cfg).items() if k != "workers"}

    def write(path, m, s):
        save_checkpoint(path, "gail_policy", {"config": config, "task": task.name, "state_dim": D, "n_skills": K,
                                              "splits": [0], "members": [{"split": 0, "state_dict": net.state_dict(),
                                                                          "obs_mean": m.tolist(),
                                                                          "obs_std": s.tolist()}]})

    write(tmp_path / CHECKPOINT, mean, std)
    policy = GAILPolicy(task, tmp_path / CHECKPOINT, 0)
    assert policy.policy.observation_space.shape == (width,)
    u = policy.act(x, 0)
    assert u.shape == (8,) and np.isfinite(u).all()
    np.testing.assert_array_equal(policy.state_std(0), std[:D])
    write(tmp_path / "old.pt", mean[:D], std[:D])
    with pytest.raises(CheckpointError, match=r"width 13.*is 16; rerun its stage"):
        GAILPolicy(task, tmp_path / "old.pt", 0)


@pytest.fixture(scope="module")
def toy_data():
    return toy_demos(40)


@pytest.mark.parametrize("name", task_names())
def test_input_widths_per_task(name):
    """The widths each baseline's policy takes (the defaults: BC / BCO hide what params.yaml hides)."""
    task = get_task(name)
    from nodeil.methods.policy_env import observation_width

    kept = task.state_dim - sum(p.dim for p in task.state_parts if p.name == "tcp_velocity")
    assert task.policy_observation_dim(["tcp_velocity"]) == kept + task.goal_dim + len(task.skills)
    assert observation_width(task) == task.state_dim + task.goal_dim + len(task.skills)

