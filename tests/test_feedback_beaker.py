"""Beaker Filling's state-feedback expert on the real simulator: success on fresh seeds, a pure
function of x (tcp_velocity unread), bounded steps and command lead, and its phases matching
the "distance" segmentation (carry, pour) in every demo."""

import numpy as np
import pytest

from nodeil.data.segment import segment_demo
from nodeil.experts import beaker_feedback as bfb
from nodeil.experts.feedback import action_lead_mm, make_feedback_env, run_feedback_episode
from nodeil.tasks.geometry import quat_angle_deg

N_EPISODES = 6
SEEDS = [20_000 + i for i in range(N_EPISODES)]


@pytest.fixture(scope="module")
def task():
    from nodeil.tasks import get_task

    return get_task("beaker_filling")


@pytest.fixture(scope="module")
def episodes(task):
    env = make_feedback_env(task, 400)
    try:
        yield [run_feedback_episode(task, env, seed, 200) for seed in SEEDS]
    finally:
        env.close()


def test_succeeds_on_fresh_seeds(episodes):
    wins = [ep.success for ep in episodes]
    assert np.mean(wins) >= 0.9, [(ep.seed, ep.metrics) for ep in episodes]
    assert np.mean([len(ep.actions) for ep in episodes if ep.success]) < 120


def test_action_is_a_function_of_the_state_alone(task, episodes):
    vel = task.part_slice("tcp_velocity")
    for ep in episodes[:2]:
        for x, u in zip(ep.states[:-1], ep.actions):
            np.testing.assert_array_equal(bfb.expert_action(task, x), u)  # what was recorded is what x gives
            np.testing.assert_array_equal(bfb.expert_action(task, x.copy()), bfb.expert_action(task, x))
            x0 = x.copy()
            x0[vel] = 0.0
            np.testing.assert_array_equal(bfb.expert_action(task, x0), u)


def test_steps_are_bounded_and_the_lead_is_small(task, episodes):
    tcp = task.part_slice("tcp_pose")
    leads = []
    for ep in episodes:
        p_cmd = task.denormalize_pos(ep.actions[:, :3])
        step = np.linalg.norm(p_cmd - ep.states[:-1, tcp][:, :3], axis=-1)
        assert step.max() <= bfb.MAX_POS_STEP + 1e-9
        rot = np.array([quat_angle_deg(u[3:7], x[tcp][3:7]) for x, u in zip(ep.states[:-1], ep.actions)])
        assert rot.max() <= np.degrees(bfb.MAX_ROT_STEP) + 1e-3
        assert np.all(ep.actions[:, -1] == -1.0)  # the gripper flag stays closed (the cup is mounted)
        leads.append(action_lead_mm(task, ep.states, ep.actions))
    lead = np.concatenate(leads)
    assert lead.mean() < 8.0 and np.percentile(lead, 95) < 12.0, (lead.mean(), np.percentile(lead, 95))


def test_both_skills_in_every_demo_at_the_experts_phase_change(task, episodes):
    for ep in episodes:
        (c0, c1), (p0, p1) = segment_demo(task, ep.states, ep.actions, 2e-4, 0.02)
        assert c0 == 0 and c1 == p0 and p1 == len(ep.actions)
        assert c1 - c0 >= 10 and p1 - p0 >= 10, ((c0, c1), (p0, p1))
        # the expert pours exactly from the step the distance rule starts the pour skill
        phases = np.array([bfb.pouring(task, x) for x in ep.states[:-1]])
        np.testing.assert_array_equal(phases, np.arange(len(ep.actions)) >= p0)
