"""Kits Assembling state-feedback expert on the real simulator: success, determinism, lead, skills
(the place and release skills and their state rules), grasp checks, and the reach_target goal (the
TCP's place pose) on numpy and torch alike."""

import numpy as np
import pytest
import torch

from nodeil.data.segment import segment_demo
from nodeil.experts import kits_feedback as kf
from nodeil.experts.feedback import action_lead_mm, make_feedback_env, run_feedback_episode
from nodeil.tasks import get_task, kits_assembling

N_EPISODES = 10
SEED0 = 20_000
TAIL = 8


@pytest.fixture(scope="module")
def task():
    return get_task("kits_assembling")


@pytest.fixture(scope="module")
def episodes(task):
    env = make_feedback_env(task, 400)
    eps = [run_feedback_episode(task, env, SEED0 + i, 300, tail_steps=TAIL) for i in range(N_EPISODES)]
    env.close()
    return eps


def test_feedback_expert_succeeds_on_fresh_seeds(episodes):
    rate = np.mean([ep.success for ep in episodes])
    assert rate >= 0.9, [ep.metrics for ep in episodes if not ep.success]
    assert np.mean([len(ep.actions) for ep in episodes]) < 250
    for ep in episodes:  # still a success at the end of the tail: the piece stays in the pocket
        assert ep.metrics["success"] == 1.0


def test_action_is_a_function_of_the_state_alone(task, episodes):
    vel = task.part_slice("tcp_velocity")
    for ep in episodes[:3]:
        for x, u in zip(ep.states[:-1], ep.actions):
            np.testing.assert_array_equal(kf.expert_action(task, x), u)  # same state -> the recorded action
            np.testing.assert_array_equal(kf.expert_action(task, x.copy()), kf.expert_action(task, x))
            x0 = x.copy()
            x0[vel] = 0.0  # the learned policy does not see the TCP velocity
            np.testing.assert_array_equal(kf.expert_action(task, x0), u)


def test_steps_are_bounded_and_command_lead_is_small(task, episodes):
    tcp = task.part_slice("tcp_pose")
    leads = np.concatenate([action_lead_mm(task, ep.states, ep.actions) for ep in episodes])
    assert leads.mean() < 10.0 and np.percentile(leads, 95) < 13.0
    for ep in episodes:
        step = np.linalg.norm(task.denormalize_pos(ep.actions[:, :3]) - ep.states[:-1, tcp][:, :3], axis=1)
        assert step.max() <= kf.MAX_POS_STEP + 1e-9
        assert np.abs(ep.actions[:, :3]).max() <= 1.0  # inside the workspace box


def test_five_skills_gripper_closes_once_and_the_release_starts_in_the_pocket(task, episodes):
    assert task.skills == ("reach", "grasp", "reach_target", "place", "release") and task.has_release_skill
    for ep in episodes:
        bounds = segment_demo(task, ep.states, ep.actions, 2e-4, 0.02)
        assert len(bounds) == 5 and all(e - s >= 2 for s, e in bounds), bounds
        # the place skill begins at the first state within PLACE_RADIUS of the slot in X-Y
        pl0 = bounds[3][0]
        xy = [kits_assembling.kits_geometry(task, x)["xy_err"] for x in ep.states[pl0 - 1:pl0 + 1]]
        assert xy[0] >= kits_assembling.PLACE_RADIUS > xy[1] and task.enters(3, ep.states[pl0]), xy
        psi = ep.actions[:, -1]
        closes = np.flatnonzero(psi < 0)
        # one closed stretch: from the first close (reach's last step) to the step before the release
        assert closes[0] == bounds[0][1] - 1 and np.all(psi[closes[0]:closes[-1] + 1] < 0)
        rel0 = bounds[4][0]
        assert closes[-1] == rel0 - 1 and np.all(psi[rel0:] > 0)
        # the release skill begins at the first state the release rule accepts, which is where the
        # expert lets go, and it lasts past the success (the tail)
        assert task.release_ready(ep.states[rel0]) and not task.release_ready(ep.states[rel0 - 1])
        assert kf.phase(task, ep.states[rel0]) == "release"
        assert bounds[4][1] - rel0 > TAIL


def test_a_piece_low_on_the_rim_is_lifted_not_pressed(task, episodes):
    """Above the pocket but 4.5 mm off in X-Y at 9 mm height (a corner over a wall): the expert
    raises the piece back into the funnel; fitting (0.5 mm off), it lowers the piece."""
    ep = episodes[0]
    bounds = segment_demo(task, ep.states, ep.actions, 2e-4, 0.02)
    x = ep.states[bounds[4][0] - 1].copy()  # holding, just above the floor
    piece, slot = task.part_slice("piece_pose"), task.part_slice("slot_pose")
    dz = {}
    for off in (0.0005, 0.0045):
        y = x.copy()
        y[piece.start:piece.start + 3] = y[slot.start:slot.start + 3] + np.array([off, 0.0, 0.009])
        y[piece.start + 3:piece.stop] = y[slot.start + 3:slot.stop]
        shift = y[piece.start:piece.start + 3] - x[piece.start:piece.start + 3]
        y[:3] = x[:3] + shift  # the TCP moves with the piece (same grasp)
        assert task.holding(y) and not task.release_ready(y)
        dz[off] = task.denormalize_pos(kf.expert_action(task, y)[:3])[2] - y[2]
    assert dz[0.0005] < -0.002 and dz[0.0045] > 0.0, dz


def test_holding_and_empty_grasp_read_from_the_state(task, episodes):
    op = task.part_slice("gripper_opening")
    ep = episodes[0]
    phases = [kf.phase(task, x) for x in ep.states[:-1]]
    start = ep.states[0]
    assert not task.holding(start) and not task.empty_grasp(start)  # fingers open at the start
    carry = ep.states[phases.index("carry")]
    assert task.holding(carry) and not task.empty_grasp(carry)
    for x in (start, carry):  # fingers closed on nothing: empty, not holding, and the expert opens
        e = x.copy()
        e[op] = 0.0
        assert task.empty_grasp(e) and not task.holding(e)
        assert kf.expert_action(task, e)[-1] > 0


def test_reach_target_goal_is_the_tcp_place_pose(task, episodes):
    for ep in episodes[:3]:
        g = task.goal(ep.states, 2)
        np.testing.assert_allclose(task.goal(torch.as_tensor(ep.states), 2).numpy(), g, atol=1e-12)
        p, q = kf.place_tcp_pose(kits_assembling.kits_geometry(task, ep.states[-1]), 0.0)
        np.testing.assert_allclose(g[-1, :3], p, atol=1e-9)
        rel0 = segment_demo(task, ep.states, ep.actions, 2e-4, 0.02)[4][0]
        # where the release starts, the TCP is (about) at its place pose
        assert np.linalg.norm(ep.states[rel0, :3] - g[rel0, :3]) < 0.01
    assert task.goal(episodes[0].states[0], 0).shape == (task.goal_dim,) == (7,)
