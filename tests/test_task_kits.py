"""Kits Assembling adapter on the real simulator: board geometry, metrics on constructed states,
seeding, the dense reward's scale, the RL env, and the planner expert + pd_ee_pose replay."""

import numpy as np
import pytest
import sapien

from nodeil.data.segment import segment_demo
from nodeil.envs.kits_assembling import complement_rects
from nodeil.experts.planners import run_planner
from nodeil.experts.recording import TcpRecorder, replay_tcp_actions
from nodeil.tasks.kits_assembling import BOARD_HALF, PIECE_RECTS


@pytest.fixture(scope="module")
def kits():
    from nodeil.tasks import get_task

    return get_task("kits_assembling")


@pytest.fixture(scope="module")
def env(kits):
    e = kits.make_env("pd_ee_pose", 300)
    yield e
    e.close()


def _yaw_pose(offset, yaw_deg: float = 0.0) -> sapien.Pose:
    a = np.radians(yaw_deg) / 2
    return sapien.Pose(offset, [np.cos(a), 0.0, 0.0, np.sin(a)])


def _place_piece(env, seed, offset, yaw_deg=0.0):
    """Put the piece at ``offset`` / ``yaw_deg`` in the slot frame (poses only, no physics step)."""
    env.reset(seed=seed)
    base = env.unwrapped
    base.piece.set_pose(base.slot_pose * _yaw_pose(offset, yaw_deg))


def test_board_top_layer_tiles_the_board_minus_the_pocket():
    c = 0.004
    holes = [(cx - hx - c, cx + hx + c, cy - hy - c, cy + hy + c) for cx, cy, hx, hy in PIECE_RECTS]
    rects = complement_rects(BOARD_HALF, holes)
    area = sum((x1 - x0) * (y1 - y0) for x0, x1, y0, y1 in rects)
    (a, b) = holes  # inflated by the clearance, the L's two arms overlap: union = sum - intersection
    inter = max(0.0, min(a[1], b[1]) - max(a[0], b[0])) * max(0.0, min(a[3], b[3]) - max(a[2], b[2]))
    assert inter == pytest.approx(0.033 * 0.008)
    hole_area = sum((h[1] - h[0]) * (h[3] - h[2]) for h in holes) - inter
    assert area == pytest.approx(4 * BOARD_HALF[0] * BOARD_HALF[1] - hole_area, abs=1e-12)
    for x0, x1, y0, y1 in rects:  # no solid cell inside the pocket
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        assert not any(h[0] < cx < h[1] and h[2] < cy < h[3] for h in holes)


def test_piece_in_slot_succeeds_and_near_misses_fail(env, kits):
    _place_piece(env, 3, [0, 0, 0])
    m = kits.metrics(env)
    assert m["success"] == 1.0 and m["translation_error_m"] < 1e-5 and m["rotation_error_deg"] < 0.05
    _place_piece(env, 3, [0.01, 0, 0], 5.0)  # within the 20 mm / 10 deg tolerances
    m = kits.metrics(env)
    assert m["success"] == 1.0 and m["translation_error_m"] == pytest.approx(0.01, abs=1e-5)
    assert m["rotation_error_deg"] == pytest.approx(5.0, abs=0.05)
    _place_piece(env, 3, [0.015, -0.015, 0])  # 21.2 mm off in X-Y
    m = kits.metrics(env)
    assert m["success"] == 0.0 and m["translation_error_m"] == pytest.approx(0.015 * np.sqrt(2), abs=1e-5)
    _place_piece(env, 3, [0, 0, 0], -12.0)  # 12 deg of yaw
    m = kits.metrics(env)
    assert m["success"] == 0.0 and m["rotation_error_deg"] == pytest.approx(12.0, abs=0.05)
    assert m["yaw_error_deg"] == pytest.approx(12.0, abs=0.05)
    _place_piece(env, 3, [0, 0, 0.01])  # aligned but lying on the 10 mm walls: not in the slot
    m = kits.metrics(env)
    assert (m["success"] == 0.0 and m["translation_error_m"] < 1e-5
            and m["height_error_m"] == pytest.approx(0.01, abs=1e-5))


def test_dense_reward_is_normalised_and_maximal_on_success(env):
    _place_piece(env, 4, [0, 0, 0])
    base = env.unwrapped
    info = base.evaluate()
    assert float(base.compute_normalized_dense_reward(None, None, info)[0]) == pytest.approx(1.0)
    env.reset(seed=4)
    info = base.evaluate()
    r = float(base.compute_normalized_dense_reward(None, None, info)[0])
    assert 0.0 < r < 1.0 / 6.0 + 1e-6  # only the reach term (<= 1 of 6) at the start


def test_initial_state_is_determined_by_the_seed(env, kits):
    env.reset(seed=11)
    a = kits.state(env)
    env.reset(seed=12)
    b = kits.state(env)
    env.reset(seed=11)
    c = kits.state(env)
    np.testing.assert_array_equal(a, c)
    for part in ("piece_pose", "slot_pose"):
        assert np.abs(a[kits.part_slice(part)] - b[kits.part_slice(part)]).max() > 1e-3
    assert a.shape == (kits.state_dim,) == (28,)


def test_rl_env_resets_and_steps(kits):
    from nodeil.experts.rl import make_rl_env

    e = make_rl_env(kits, "pd_ee_delta_pose", 50)
    try:
        obs, _ = e.reset(seed=0)
        obs2, r, *_ = e.step(np.zeros(e.action_space.shape, dtype=np.float32))
        assert obs.shape == obs2.shape and np.isfinite(obs2).all() and 0.0 <= float(r) <= 1.0
    finally:
        e.close()


def test_planner_expert_solves_seeds_replays_and_segments(kits, env):
    rec = TcpRecorder(kits.make_env(kits.planner_control_mode, 300), kits)
    try:
        for seed in (1000, 1001):
            assert run_planner(kits, rec, seed)
            actions = np.stack(rec.actions)
            ep = replay_tcp_actions(kits, env, seed, actions)
            assert ep.success, ep.metrics
            assert ep.states.shape == (len(actions) + 1, 28)
            assert np.abs(actions[:, :3]).max() <= 1.0  # the workspace box covers the expert's TCP
            bounds = segment_demo(kits, ep.states, ep.actions, settle_tol=2e-4, threshold=0.02)
            assert len(bounds) == len(kits.skills) == 5 and all(b - a >= 2 for a, b in bounds), bounds
            assert bounds[-1][1] == len(actions) and actions[-1, -1] > 0  # ends released
    finally:
        rec.close()
