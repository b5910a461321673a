"""Excavating's state-feedback expert on the real simulator: it succeeds on fresh seeds, its
action is a function of the state alone (tcp_velocity unused), its command leads the TCP by a
small step, and its demos segment into every skill under the distance rule."""

import numpy as np
import pytest

from nodeil.data.segment import segment_demo
from nodeil.experts.feedback import action_lead_mm, expert_action, make_feedback_env, run_feedback_episode

SEEDS = [20_000 + i for i in range(10)]


@pytest.fixture(scope="module")
def task():
    from nodeil.tasks import get_task

    return get_task("excavating")


@pytest.fixture(scope="module")
def episodes(task):
    env = make_feedback_env(task, 400)
    try:
        yield [run_feedback_episode(task, env, seed, 150) for seed in SEEDS]
    finally:
        env.close()


def test_feedback_expert_succeeds_on_fresh_seeds(episodes):
    wins = [ep.success for ep in episodes]
    assert np.mean(wins) >= 0.9, [(ep.seed, ep.success, len(ep.actions), ep.metrics) for ep in episodes]
    assert all(len(ep.actions) <= 100 for ep in episodes if ep.success)


def test_action_is_a_function_of_the_state_alone(task, episodes):
    vel = task.part_slice("tcp_velocity")
    for ep in episodes[:3]:
        for x, u in zip(ep.states[:-1], ep.actions):
            np.testing.assert_array_equal(expert_action(task, x), u)  # recorded action replays from x
            np.testing.assert_array_equal(expert_action(task, x.copy()), expert_action(task, x))
            x0 = x.copy()
            x0[vel] = 0.0
            np.testing.assert_array_equal(expert_action(task, x0), u)  # tcp_velocity is not read
            assert u.shape == (8,) and np.abs(u[:3]).max() < 1.0 and u[7] == 1.0
            assert np.linalg.norm(u[3:7]) == pytest.approx(1.0, abs=1e-6)


def test_command_leads_the_tcp_by_a_small_step(task, episodes):
    lead = np.concatenate([action_lead_mm(task, ep.states, ep.actions) for ep in episodes])
    assert lead.mean() < 12.0 and np.percentile(lead, 95) < 15.0, (lead.mean(), np.percentile(lead, 95))
    # each target is at most 15 mm from the TCP it was computed from
    for ep in episodes:
        tcp = ep.states[:-1, task.part_slice("tcp_pose")][:, :3]
        step = np.linalg.norm(task.denormalize_pos(ep.actions[:, :3]) - tcp, axis=-1)
        assert step.max() <= 0.015 + 1e-9


def test_demos_segment_into_every_skill(task, episodes):
    for ep in episodes:
        if not ep.success:
            continue
        bounds = segment_demo(task, ep.states, ep.actions, 2e-4, 0.02)
        assert [e - s >= 2 for s, e in bounds] == [True] * len(task.skills), (ep.seed, bounds)
