"""Hanging adapter on the real simulator: metrics on constructed states, seeding, release, expert."""

import numpy as np
import pytest
import torch

from nodeil.data.segment import segment_demo
from nodeil.envs import hanging as HE
from nodeil.experts.planners import run_planner
from nodeil.experts.recording import TcpRecorder, replay_tcp_actions
from nodeil.tasks import get_task
from nodeil.tasks import hanging as H


@pytest.fixture(scope="module")
def task():
    return get_task("hanging")


@pytest.fixture(scope="module")
def env(task):
    e = task.make_env("pd_ee_pose", 150)
    yield e
    e.close()


def _drape(env, seed: int, offset: float, settle: int = 30):
    """Lay the strip straight across the rod, its middle ``offset`` m off the axis (across the rod),
    release it and let it settle with the arm parked: a constructed state with a known answer."""
    env.reset(seed=seed)
    base = env.unwrapped
    base.release()
    n_rod = np.array([np.cos(base.rod_yaw), np.sin(base.rod_yaw), 0.0])  # across the rod
    p = base.rod_p + offset * n_rod + np.array([0, 0, H.ROD_RADIUS + H.LINK_RADIUS + 0.002])
    q = H.yaw_quat(base.rod_yaw)
    from mani_skill.utils.structs import Pose

    base.towel.set_root_pose(Pose.create_from_pq(p=torch.tensor(p[None], dtype=torch.float32),
                                                 q=torch.tensor(q[None], dtype=torch.float32)))
    n = len(base.towel.active_joints)
    base.towel.set_qpos(torch.zeros((1, n)))
    base.towel.set_qvel(torch.zeros((1, n)))
    park = env.unwrapped.agent.tcp.pose.raw_pose[0].numpy().astype(np.float64)
    task = get_task("hanging")
    u = np.concatenate([task.normalize_pos(park[:3]), park[3:7], [1.0]])
    for _ in range(settle):
        env.step(task.env_action(env, u))
    return task.metrics(env)


def test_centred_drape_succeeds_and_off_rod_fails(env, task):
    m = _drape(env, 3, 0.0)
    assert m["success"] == 1.0 and m["released"] == 1.0
    assert m["translation_error_m"] < 0.005 and m["rotation_error_deg"] < 10.0  # it flops down from straight
    # 0.25 m beside the rod: the strip falls onto the table, far from the rod
    m = _drape(env, 3, 0.25)
    assert m["success"] == 0.0 and m["translation_error_m"] > 0.2 and m["min_link_height_m"] < H.GROUND_CLEARANCE


def test_held_strip_off_centre_has_known_error_and_fails(env, task):
    """A near miss: the strip still held 30 mm off the rod axis (across it), above the rod."""
    env.reset(seed=4)
    base = env.unwrapped
    n_rod = np.array([np.cos(base.rod_yaw), np.sin(base.rod_yaw), 0.0])
    p = base.rod_p + 0.03 * n_rod + np.array([0.0, 0.0, 0.05])
    from mani_skill.utils.structs import Pose

    base.towel.set_root_pose(Pose.create_from_pq(p=torch.tensor(p[None], dtype=torch.float32),
                                                 q=torch.tensor(H.yaw_quat(base.rod_yaw)[None], dtype=torch.float32)))
    m = task.metrics(env)
    assert m["success"] == 0.0 and m["released"] == 0.0
    assert m["translation_error_m"] == pytest.approx(0.03, abs=1e-4)
    assert m["rotation_error_deg"] == pytest.approx(0.0, abs=0.05)


def test_rest_bend_is_the_simulated_droop():
    """REST_BEND (the strip's start shape) must match what the simulator settles to; if the strip's
    constants change, regenerate it with ``python -m nodeil.envs.hanging``."""
    np.testing.assert_allclose(HE.measure_rest_bend(), HE.REST_BEND, atol=0.01)


def test_success_waits_for_release_and_settling(env, task):
    env.reset(seed=5)
    base = env.unwrapped
    assert task.metrics(env)["success"] == 0.0 and task.metrics(env)["released"] == 0.0
    m = _drape(env, 5, 0.0, settle=H.SETTLE_STEPS - 1)  # on the rod, but released too recently
    assert m["success"] == 0.0 and base.steps_since_release == H.SETTLE_STEPS - 1


def test_rotation_error_is_the_yaw_between_strip_and_rod(env, task):
    env.reset(seed=7)
    base = env.unwrapped
    yaw = base.rod_yaw + np.radians(30.0)
    from mani_skill.utils.structs import Pose

    base.towel.set_root_pose(Pose.create_from_pq(p=torch.tensor(base.rod_p[None] + [[0, 0, 0.1]], dtype=torch.float32),
                                                 q=torch.tensor(H.yaw_quat(yaw)[None], dtype=torch.float32)))
    assert task.metrics(env)["rotation_error_deg"] == pytest.approx(30.0, abs=0.05)


def test_gripper_flag_releases_inside_step(env, task):
    env.reset(seed=9)
    x = task.state(env)
    hold = np.concatenate([task.normalize_pos(x[:3]), x[3:7], [-1.0]])
    env.step(task.env_action(env, hold))
    assert task.state(env)[task.part_slice("released")][0] == 0.0
    hold[-1] = 1.0
    env.step(task.env_action(env, hold))
    assert task.state(env)[task.part_slice("released")][0] == 1.0
    hold[-1] = -1.0  # closing again does not re-attach
    env.step(task.env_action(env, hold))
    assert env.unwrapped.released


def test_initial_state_is_determined_by_the_seed(env, task):
    env.reset(seed=11)
    a = task.state(env)
    env.reset(seed=12)
    b = task.state(env)
    env.reset(seed=11)
    c = task.state(env)
    np.testing.assert_array_equal(a, c)
    assert np.abs(a - b).max() > 1e-3
    assert a.shape == (task.state_dim,) == (27,)
    # goals are the waypoint parts, offsets of the rod centre
    np.testing.assert_allclose(task.goal(a, 0), a[task.part_slice("rod_pose")][:3] + [0, 0, H.CARRY_CLEARANCE])
    assert task.goal(torch.as_tensor(a), 1).shape == (3,)


def test_expert_and_its_tcp_relabel_replay_succeed_and_segment(task, env):
    rec = TcpRecorder(task.make_env(task.planner_control_mode, 150), task)
    try:
        for seed in (1000, 1001):
            assert run_planner(task, rec, seed)
            actions = np.stack(rec.actions)
            assert len(actions) <= 150
            ep = replay_tcp_actions(task, env, seed, actions)
            assert ep.success, ep.metrics
            assert ep.states.shape == (len(actions) + 1, 27)
            lo, hi = task.normalize_pos(ep.states[:, :3]).min(), task.normalize_pos(ep.states[:, :3]).max()
            assert -1.0 <= lo and hi <= 1.0  # the workspace box covers the demo
            bounds = segment_demo(task, ep.states, ep.actions, settle_tol=2e-4, threshold=0.02)
            assert len(bounds) == 2 and all(e - s >= 2 for s, e in bounds)
    finally:
        rec.close()


def test_rl_env_resets_and_steps_with_a_normalised_dense_reward(task):
    from nodeil.experts.rl import make_rl_env

    e = make_rl_env(task, "pd_ee_delta_pose", 50)
    try:
        obs, _ = e.reset(seed=0)
        assert obs.shape == e.observation_space.shape and np.isfinite(obs).all()
        for _ in range(3):
            obs, r, terminated, truncated, info = e.step(np.zeros(e.action_space.shape))
            assert 0.0 <= float(r) <= 1.0 and not terminated
    finally:
        e.close()
