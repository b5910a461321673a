"""Kits Assembling state-feedback expert on the real simulator: success, determinism, lead, skills,
grasp checks, and the reach_target goal (the TCP's place pose) on numpy and torch alike."""

import numpy as np
import pytest
import torch

from nodeil.data.segment import segment_demo
from nodeil.experts import kits_feedback as kf
from nodeil.experts.feedback import action_lead_mm, make_feedback_env, run_feedback_episode
from nodeil.tasks import get_task

N_EPISODES = 10
SEED0 = 20_000


@pytest.fixture(scope="module")
def task():
    return get_task("kits_assembling")


@pytest.fixture(scope="module")
def episodes(task):
    env = make_feedback_env(task, 400)
    eps = [run_feedback_episode(task, env, SEED0 + i, 300) for i in range(N_EPISODES)]
    env.close()
    return eps


def test_feedback_expert_succeeds_on_fresh_seeds(episodes):
    rate = np.mean([ep.success for ep in episodes])
    assert rate >= 0.9, [ep.metrics for ep in episodes if not ep.success]
    assert np.mean([len(ep.actions) for ep in episodes]) < 250


def test_action_is_a_function_of_the_state_alone(task, episodes):
    vel = task.part_slice("tcp_velocity")
    for ep in episodes[:3]:
        for x, u in zip(ep.states[:-1], ep.actions):
            np.testing.assert_array_equal(task.expert_action(x), u)  # same state -> the recorded action
            np.testing.assert_array_equal(task.expert_action(x.copy()), task.expert_action(x))
            x0 = x.copy()
            x0[vel] = 0.0  # the learned policy does not see the TCP velocity
            np.testing.assert_array_equal(task.expert_action(x0), u)


def test_steps_are_bounded_and_command_lead_is_small(task, episodes):
    tcp = task.part_slice("tcp_pose")
    leads = np.concatenate([action_lead_mm(task, ep.states, ep.actions) for ep in episodes])
    assert leads.mean() < 10.0 and np.percentile(leads, 95) < 13.0
    for ep in episodes:
        step = np.linalg.norm(task.denormalize_pos(ep.actions[:, :3]) - ep.states[:-1, tcp][:, :3], axis=1)
        assert step.max() <= kf.MAX_POS_STEP + 1e-9
        assert np.abs(ep.actions[:, :3]).max() <= 1.0  # inside the workspace box


def test_three_skills_gripper_closes_once_and_releases_at_the_end(task, episodes):
    for ep in episodes:
        bounds = segment_demo(task, ep.states, ep.actions, 2e-4, 0.02)
        assert len(bounds) == 3 and all(e - s >= 2 for s, e in bounds), bounds
        psi = ep.actions[:, -1]
        closes = np.flatnonzero(psi < 0)
        # one closed stretch: from the first close (reach's last step) to the release
        assert closes[0] == bounds[0][1] - 1 and np.all(psi[closes[0]:closes[-1] + 1] < 0)
        if ep.success:
            assert psi[-1] > 0 and kf.phase(task, ep.states[-2]) == "release"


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
        assert task.expert_action(e)[-1] > 0


def test_reach_target_goal_is_the_tcp_place_pose(task, episodes):
    for ep in episodes[:3]:
        g = task.goal(ep.states, 2)
        np.testing.assert_allclose(task.goal(torch.as_tensor(ep.states), 2).numpy(), g, atol=1e-12)
        p, q = kf.place_tcp_pose(kf.kits_geometry(task, ep.states[-1]), 0.0)
        np.testing.assert_allclose(g[-1, :3], p, atol=1e-9)
        if ep.success:  # the TCP ends (about) at its place pose
            assert np.linalg.norm(ep.states[-1, :3] - g[-1, :3]) < 0.01
    assert task.goal(episodes[0].states[0], 0).shape == (task.goal_dim,) == (7,)
