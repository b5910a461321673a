"""Beaker Filling on the real simulator: geometry vs the glb, metrics on constructed states,
seeding, the rigid cup mount, and the scripted expert + its pd_ee_pose replay + segmentation."""

import numpy as np
import pytest
import sapien
import torch

from nodeil.data.segment import segment_demo
from nodeil.envs import beaker_filling as bfe
from nodeil.experts.planners import run_planner
from nodeil.experts.recording import TcpRecorder, replay_tcp_actions
from nodeil.tasks import beaker_filling as bf
from nodeil.tasks.geometry import normalize_quat, quat_angle_deg


@pytest.fixture(scope="module")
def task():
    from nodeil.tasks import get_task

    return get_task("beaker_filling")


@pytest.fixture(scope="module")
def env(task):
    e = task.make_env("pd_ee_pose", 200)
    yield e
    e.close()


def _place_particles(env, positions, speed=None):
    base = env.unwrapped
    for i, (p, pos) in enumerate(zip(base.particles, positions)):
        p.set_pose(sapien.Pose(p=pos))
        v = np.zeros(3) if speed is None or i != 0 else np.array([speed, 0.0, 0.0])
        p.set_linear_velocity(torch.tensor(v[None], dtype=torch.float32))
        p.set_angular_velocity(torch.zeros((1, 3)))


def _floor_grid(center_xy, n, z):
    """n sphere centres on a square grid 11 mm apart whose centroid is ``center_xy``, at height z."""
    k = int(np.ceil(np.sqrt(n)))
    idx = np.arange(n)
    off = np.stack([idx % k, idx // k], 1) * 0.011
    off = off - off.mean(0)
    return np.column_stack([center_xy + off, np.full(n, z)])


def test_collision_geometry_matches_the_glb():
    import trimesh

    v = trimesh.load(str(bfe.BEAKER_GLB)).to_geometry().vertices
    r = np.hypot(v[:, 0], v[:, 1])
    below_spout, rim = v[:, 2] < 1.8, v[:, 2] > 1.95  # the spout flares out above 1.8
    assert r[below_spout].max() * bf.BEAKER_SCALE == pytest.approx(bf.BEAKER_R_OUT, abs=1e-4)
    assert r[rim].min() * bf.BEAKER_SCALE == pytest.approx(bf.BEAKER_R_IN, abs=1e-4)
    assert v[:, 2].max() * bf.BEAKER_SCALE == pytest.approx(bf.BEAKER_HEIGHT, abs=1e-4)


def test_tcp_quat_at_tilt_is_sapiens_pose_product_bit_for_bit():
    """The numpy tcp_quat_at_tilt (the task module imports no SAPIEN) equals the SAPIEN float32 Pose
    product it replaced exactly: TCP_CARRY feeds the start IK and CUP_IN_TCP, i.e. every episode."""
    angles = np.concatenate([np.radians(np.linspace(-360.0, 360.0, 1441)), [0.0, np.radians(bf.POUR_ANGLE_DEG / 2)],
                             np.random.default_rng(0).uniform(-7.0, 7.0, 500)])
    for a in angles:
        q = sapien.Pose(q=bf._quat_about_x(a - np.radians(bf.CUP_PRETILT_DEG))) * sapien.Pose(q=bf.TCP_DOWN)
        ref = normalize_quat(np.asarray(q.q))
        np.testing.assert_array_equal(bf.tcp_quat_at_tilt(a), ref, err_msg=f"tilt {a} rad")
    np.testing.assert_array_equal(bf.TCP_CARRY, bf.tcp_quat_at_tilt(0.0))


def test_all_in_at_rest_succeeds_with_the_centroid_offset_as_error(env, task):
    env.reset(seed=5)
    base = env.unwrapped
    axis = np.asarray(base.beaker.pose.sp.p)
    n = base.n_particles
    pos = _floor_grid(axis[:2] + [0.01, 0.0], n, bf.BEAKER_FLOOR + bf.PARTICLE_RADIUS + 1e-3)
    _place_particles(env, pos)
    m = task.metrics(env)
    assert m["success"] == 1.0 and m["fill_fraction"] == 1.0
    assert m["translation_error_m"] == pytest.approx(0.01, abs=1e-5)
    # the cup is upright at the start: the tilt falls short of the pour by the whole pouring angle
    assert m["rotation_error_deg"] == pytest.approx(bf.POUR_ANGLE_DEG, abs=0.05)
    assert set(m) >= {"success", "translation_error_m", "rotation_error_deg", "fill_fraction"}
    assert all(np.isfinite(v) for v in m.values())


def test_near_miss_and_moving_particles_fail(env, task):
    env.reset(seed=5)
    base = env.unwrapped
    axis = np.asarray(base.beaker.pose.sp.p)
    n = base.n_particles
    z_in = bf.BEAKER_FLOOR + bf.PARTICLE_RADIUS + 1e-3
    n_out = int(np.ceil(0.1 * n)) + 1  # 4 of 32 out: 87.5 % < 90 %
    inside = _floor_grid(axis[:2], n - n_out, z_in)
    outside = _floor_grid(axis[:2] + [0.0, 0.15], n_out, bf.PARTICLE_RADIUS)  # on the table beside it
    _place_particles(env, np.vstack([inside, outside]))
    m = task.metrics(env)
    assert m["success"] == 0.0 and m["fill_fraction"] == pytest.approx((n - n_out) / n)
    centroid = np.vstack([inside, outside]).mean(0)
    assert m["translation_error_m"] == pytest.approx(np.linalg.norm(centroid[:2] - axis[:2]), abs=1e-5)
    # all in, but one sphere still moving at 0.2 m/s: not at rest yet
    _place_particles(env, _floor_grid(axis[:2], n, z_in), speed=0.2)
    assert task.metrics(env)["success"] == 0.0
    # the cup tilted 100 deg about x falls 15 deg short of the 115 deg pour
    base.cup.set_pose(sapien.Pose(p=base.cup.pose.sp.p, q=[np.cos(np.radians(50)), np.sin(np.radians(50)), 0, 0]))
    assert task.metrics(env)["rotation_error_deg"] == pytest.approx(bf.POUR_ANGLE_DEG - 100.0, abs=1e-3)


def test_initial_state_is_determined_by_the_seed(env, task):
    env.reset(seed=11)
    a = task.state(env)
    env.reset(seed=12)
    b = task.state(env)
    env.reset(seed=11)
    c = task.state(env)
    np.testing.assert_array_equal(a, c)
    beaker, tcp = task.part_slice("beaker_pose"), task.part_slice("tcp_pose")
    assert np.abs(a[beaker][:2] - b[beaker][:2]).max() > 1e-3 and np.abs(a[tcp][:3] - b[tcp][:3]).max() > 1e-3
    assert a.shape == (task.state_dim,) == (36,)
    assert [p.name for p in task.state_parts[:2]] == ["tcp_pose", "tcp_velocity"]
    # the goal is a slice of x, the same on numpy and torch
    for k in range(len(task.skills)):
        np.testing.assert_array_equal(task.goal(torch.as_tensor(a), k).numpy(), task.goal(a, k))
    assert task.goal_dim == 7


def test_cup_stays_fixed_to_the_hand_through_fast_motion(env, task):
    env.reset(seed=3)
    base = env.unwrapped
    start = base.agent.tcp.pose.sp
    worst_p = worst_q = 0.0
    for t in range(24):  # jump 8 cm and 40 deg back and forth every 4 control steps
        sign = 1.0 if (t // 4) % 2 else -1.0
        q = sapien.Pose(q=bf._quat_about_x(np.radians(20 * sign))) * sapien.Pose(q=start.q)
        u = np.concatenate([task.normalize_pos(np.asarray(start.p) + [0.0, 0.04 * sign, 0.0]), q.q, [-1.0]])
        env.step(task.env_action(env, u))
        rel = bfe.CUP_IN_TCP.inv() * base.agent.tcp.pose.sp.inv() * base.cup.pose.sp
        worst_p = max(worst_p, float(np.linalg.norm(rel.p)))
        worst_q = max(worst_q, float(quat_angle_deg(rel.q, np.array([1.0, 0, 0, 0]))))
    assert worst_p < 2e-3 and worst_q < 1.0, (worst_p, worst_q)


def test_expert_solves_seeds_replays_and_segments(task, env):
    rec = TcpRecorder(task.make_env(task.planner_control_mode, 200), task)
    try:
        for seed in (1000, 1001):
            assert run_planner(task, rec, seed), task.metrics(rec)
            actions = np.stack(rec.actions)
            assert len(actions) <= 150
            assert np.all(actions[:, -1] == -1.0)  # the gripper flag never changes
            ep = replay_tcp_actions(task, env, seed, actions)
            assert ep.success, ep.metrics
            assert ep.states.shape == (len(actions) + 1, 36)
            tcp = ep.states[:, :3]
            assert np.all(tcp >= task.workspace_low) and np.all(tcp <= task.workspace_high)
            q = ep.states[:, 3:7]  # the sign-aligned TCP quaternion never flips during carry + pour
            assert np.all((q[1:] * q[:-1]).sum(-1) > 0.9)
            bounds = segment_demo(task, ep.states, ep.actions, settle_tol=2e-4, threshold=0.02)
            assert [e - s for s, e in bounds] and all(e - s >= 10 for s, e in bounds), bounds
    finally:
        rec.close()
