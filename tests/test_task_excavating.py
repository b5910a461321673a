"""Excavating adapter on the real simulator: metrics on constructed scoop poses, seeding, the
rigid scoop attachment, the scripted expert + pd_ee_pose replay, and its segmentation."""

import numpy as np
import pytest
import sapien
import torch

from nodeil.data.segment import segment_demo
from nodeil.experts.planners import run_planner
from nodeil.experts.recording import TcpRecorder, replay_tcp_actions
from nodeil.tasks.excavating import (
    DIG_PITCH_DEG,
    LIFT_PITCH_DEG,
    N_PARTICLES,
    PARTICLE_RADIUS,
    POOL_INNER_HALF,
    SCOOP_DEPTH,
    TIP_LOCAL,
    quat_to_matrix,
    scoop_quat,
)
from nodeil.tasks.geometry import quat_angle_deg


@pytest.fixture(scope="module")
def task():
    from nodeil.tasks import get_task

    return get_task("excavating")


@pytest.fixture(scope="module")
def env(task):
    e = task.make_env("pd_ee_pose", 200)
    yield e
    e.close()


def _place_tip(env, tip, pitch_deg=DIG_PITCH_DEG):
    """Put the scoop (no stepping) so that its tip is at ``tip`` (world)."""
    q = scoop_quat(pitch_deg)
    env.unwrapped.scoop.set_pose(sapien.Pose(p=tip - quat_to_matrix(q) @ TIP_LOCAL, q=q))


def _target_level(env):
    base = env.unwrapped
    return base.pool_p, base.surface_z - base.target_depth


def test_tip_below_target_depth_succeeds_and_near_misses_fail(env, task):
    env.reset(seed=3)
    pool, level = _target_level(env)
    _place_tip(env, np.array([pool[0], pool[1], level + 0.005]))  # 5 mm short of the depth
    m = task.metrics(env)
    assert m["success"] == 0.0 and m["translation_error_m"] == pytest.approx(0.005, abs=1e-5)
    assert m["rotation_error_deg"] == pytest.approx(0.0, abs=0.05)
    _place_tip(env, np.array([pool[0] + POOL_INNER_HALF + 0.01, pool[1], level - 0.003]))  # deep but 10 mm outside
    m = task.metrics(env)
    assert m["success"] == 0.0 and m["translation_error_m"] == pytest.approx(0.005, abs=1e-5)  # still the best so far
    env.reset(seed=3)
    _place_tip(env, np.array([pool[0] + POOL_INNER_HALF + 0.01, pool[1], level - 0.003]))
    m = task.metrics(env)
    assert m["success"] == 0.0 and m["translation_error_m"] == pytest.approx(0.01, abs=1e-5)
    _place_tip(env, np.array([pool[0] + 0.02, pool[1] - 0.03, level - 0.003]), pitch_deg=DIG_PITCH_DEG + 10)
    m = task.metrics(env)
    assert m["success"] == 1.0 and m["translation_error_m"] == 0.0
    assert m["rotation_error_deg"] == pytest.approx(10.0, abs=0.05)
    _place_tip(env, np.array([pool[0], pool[1], level + 0.05]))  # success is latched for the episode
    m = task.metrics(env)
    assert m["success"] == 1.0 and m["translation_error_m"] == 0.0
    assert all(np.isfinite(v) for v in m.values())


def test_lifted_particles_counts_spheres_in_the_raised_scoop(env, task):
    env.reset(seed=4)
    base = env.unwrapped
    assert task.metrics(env)["lifted_particles"] == 0.0  # the bed at rest
    q = scoop_quat(LIFT_PITCH_DEG)
    p = np.array([0.0, 0.0, 0.3])
    base.scoop.set_pose(sapien.Pose(p=p, q=q))
    z = SCOOP_DEPTH - 0.003 - PARTICLE_RADIUS  # resting on the plate (scoop frame; -z is up)
    for i, y in enumerate((-0.012, 0.0, 0.012)):
        world = p + quat_to_matrix(q) @ np.array([0.0, y, z])
        base._particle_list[i].set_pose(sapien.Pose(p=world))
    base._particle_list[3].set_pose(sapien.Pose(p=p + np.array([0.2, 0.0, 0.0])))  # lifted, not in the scoop
    assert task.metrics(env)["lifted_particles"] == 3.0


def test_initial_state_is_determined_by_the_seed(env, task):
    env.reset(seed=11)
    a = task.state(env)
    env.reset(seed=12)
    b = task.state(env)
    env.reset(seed=11)
    c = task.state(env)
    np.testing.assert_array_equal(a, c)
    assert a.shape == (task.state_dim,) == (30,)
    for part in ("tcp_pose", "pool_pose", "target_depth"):  # start pose, pool position, depth all vary
        assert np.abs(a[task.part_slice(part)] - b[task.part_slice(part)]).max() > 1e-4, part
    assert len(env.unwrapped.particles.pose.p) == N_PARTICLES


def test_goal_is_slicing_of_the_waypoint_parts(task):
    x = np.arange(task.state_dim, dtype=np.float64)
    for k, part in enumerate(("predig_point", "dig_point", "lift_point")):
        np.testing.assert_array_equal(task.goal(x, k), x[task.part_slice(part)])
    xt = torch.arange(2 * task.state_dim, dtype=torch.float64).reshape(2, -1)
    assert task.goal(xt, 1).shape == (2, 3) and task.goal_dim == 3


def test_expert_replays_lifts_spheres_and_segments_into_every_skill(task, env):
    rec = TcpRecorder(task.make_env(task.planner_control_mode, 200), task)
    try:
        for seed in (1000, 1001):
            assert run_planner(task, rec, seed)
            assert len(rec.actions) <= 150
            ep = replay_tcp_actions(task, env, seed, np.stack(rec.actions))
            assert ep.success, ep.metrics
            assert ep.metrics["lifted_particles"] >= 1  # dig, drag, lift: some spheres end up in the scoop
            assert ep.states.shape == (len(rec.actions) + 1, 30)
            assert np.abs(ep.actions[:, :3]).max() < 1.0  # the workspace box covers every TCP target
            bounds = segment_demo(task, ep.states, ep.actions, settle_tol=2e-4, threshold=0.02)
            assert [e - s >= 2 for s, e in bounds] == [True] * 3
    finally:
        rec.close()


def test_scoop_stays_fixed_to_the_hand_while_digging(task, env):
    """The drive from tools.attach_rigidly holds the scoop on the TCP frame in the bed too."""
    from nodeil.experts.excavating_expert import plan

    env.reset(seed=5)
    base = env.unwrapped
    worst_p = worst_deg = deepest = 0.0
    for p, q in plan(task, task.state(env)):
        env.step(task.env_action(env, np.concatenate([task.normalize_pos(p), task._aligned("action", q), [1.0]])))
        tcp, scoop = base.agent.tcp.pose, base.scoop.pose
        worst_p = max(worst_p, float(torch.linalg.norm(tcp.p - scoop.p)))
        worst_deg = max(worst_deg, float(quat_angle_deg(tcp.q.numpy()[0], scoop.q.numpy()[0])))
        deepest = max(deepest, base.surface_z - base.tip_position()[2])
    assert deepest > base.target_depth  # the check covered the dig
    assert worst_p < 0.003 and worst_deg < 2.0, (worst_p, worst_deg)


def test_rl_env_resets_and_steps_in_state_obs(task):
    from nodeil.experts.rl import make_rl_env

    e = make_rl_env(task, "pd_ee_delta_pose", 50)
    try:
        obs, _ = e.reset(seed=0)
        assert obs.ndim == 1 and np.isfinite(obs).all()
        obs, reward, terminated, truncated, info = e.step(e.action_space.sample())
        assert np.isfinite(obs).all() and 0.0 <= float(reward) <= 1.0 and "success" in info
    finally:
        e.close()
