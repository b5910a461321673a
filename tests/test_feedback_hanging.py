"""Hanging state-feedback expert on the real simulator: success, determinism, lead, skills."""

import numpy as np
import pytest

from nodeil.data.segment import segment_demo
from nodeil.experts import hanging_feedback as hf
from nodeil.experts.feedback import action_lead_mm, make_feedback_env, run_feedback_episode
from nodeil.tasks import get_task

N_EPISODES = 10
SEED0 = 20_000


@pytest.fixture(scope="module")
def task():
    return get_task("hanging")


@pytest.fixture(scope="module")
def episodes(task):
    env = make_feedback_env(task, 400)
    eps = [run_feedback_episode(task, env, SEED0 + i, 200) for i in range(N_EPISODES)]
    env.close()
    return eps


def test_feedback_expert_succeeds_on_fresh_seeds(episodes):
    rate = np.mean([ep.success for ep in episodes])
    assert rate >= 0.9, [ep.metrics for ep in episodes if not ep.success]


def test_action_is_a_function_of_the_state_alone(task, episodes):
    vel = task.part_slice("tcp_velocity")
    for ep in episodes[:3]:
        for x, u in zip(ep.states[:-1], ep.actions):
            np.testing.assert_array_equal(hf.expert_action(task, x), u)  # same state -> the recorded action
            np.testing.assert_array_equal(hf.expert_action(task, x.copy()), hf.expert_action(task, x))
            x0 = x.copy()
            x0[vel] = 0.0  # the learned policy does not see the TCP velocity
            np.testing.assert_array_equal(hf.expert_action(task, x0), u)


def test_steps_are_bounded_and_command_lead_is_small(task, episodes):
    tcp = task.part_slice("tcp_pose")
    leads = np.concatenate([action_lead_mm(task, ep.states, ep.actions) for ep in episodes])
    assert leads.mean() < 10.0 and np.percentile(leads, 95) < 13.0
    for ep in episodes:
        step = np.linalg.norm(task.denormalize_pos(ep.actions[:, :3]) - ep.states[:-1, tcp][:, :3], axis=1)
        assert step.max() <= hf.MAX_POS_STEP + 1e-9


def test_both_skills_and_release_inside_the_release_skill(task, episodes):
    rel = task.part_slice("release_point")
    tcp = task.part_slice("tcp_pose")
    for ep in episodes:
        bounds = segment_demo(task, ep.states, ep.actions, 2e-4, 0.02)
        assert len(bounds) == 2 and all(e - s >= 2 for s, e in bounds)
        opens = np.flatnonzero(ep.actions[:, -1] > 0)
        if len(opens):  # the first opening command (the release) lies in the release skill, at the point
            t = int(opens[0])
            assert t >= bounds[1][0]
            assert np.linalg.norm(ep.states[t, tcp][:3] - ep.states[t, rel]) < hf.RELEASE_TOL
            assert np.all(ep.actions[t:, -1] > 0)  # and stays open (released is in x)
