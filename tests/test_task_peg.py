"""Peg Insertion adapter on the real simulator: metrics on constructed states, seeding, expert."""

import numpy as np
import pytest
import sapien

from nodeil.experts.planners import run_planner
from nodeil.experts.recording import TcpRecorder, replay_tcp_actions


@pytest.fixture(scope="module")
def env(peg):
    e = peg.make_env("pd_ee_pose", 400)
    yield e
    e.close()


def _place_peg(env, seed, offset):
    env.reset(seed=seed)
    base = env.unwrapped
    base.peg.set_pose(base.goal_pose * sapien.Pose(offset))


def test_paper_geometry(env, peg):
    env.reset(seed=0)
    base = env.unwrapped
    assert float(base.peg_half_sizes[0, 1]) == pytest.approx(0.0125)  # 25 mm face
    assert float(base.box_hole_radii[0]) == pytest.approx(0.017)  # 34 mm hole


def test_peg_at_goal_succeeds_and_25mm_off_fails(env, peg):
    _place_peg(env, 3, [0, 0, 0])
    m = peg.metrics(env)
    assert m["success"] == 1.0 and m["translation_error_m"] < 1e-4 and m["rotation_error_deg"] < 0.1
    _place_peg(env, 3, [0, 0.025, 0])  # 25 mm sideways: outside the 17 mm hole half-width
    m = peg.metrics(env)
    assert m["success"] == 0.0 and m["translation_error_m"] == pytest.approx(0.025, abs=1e-4)
    _place_peg(env, 3, [-0.05, 0, 0])  # 50 mm short of the centre: not inserted deep enough
    m = peg.metrics(env)
    assert m["success"] == 0.0 and m["translation_error_m"] == pytest.approx(0.035, abs=1e-4)


def test_initial_state_is_determined_by_the_seed(env, peg):
    env.reset(seed=11)
    a = peg.state(env)
    env.reset(seed=12)
    b = peg.state(env)
    env.reset(seed=11)
    c = peg.state(env)
    np.testing.assert_array_equal(a, c)
    assert np.abs(a - b).max() > 1e-3
    assert a.shape == (peg.state_dim,) == (31,)


def test_planner_expert_solves_seeds_and_its_tcp_relabel_replays(peg, env):
    rec = TcpRecorder(peg.make_env("pd_joint_pos", 600), peg)
    try:
        for seed in (1000, 1001):
            assert run_planner(peg, rec, seed)
            ep = replay_tcp_actions(peg, env, seed, np.stack(rec.actions))
            assert ep.success, ep.metrics
            assert ep.states.shape == (len(rec.actions) + 1, 31)
    finally:
        rec.close()
