"""Peg Insertion state-feedback expert on the real simulator: success on fresh seeds (also with the
DART execution noise the default demos use), same state -> same action, bounded steps and small
command lead, the four gripper-rule skills (the insert entered by its state rule), grasp checks, and
the grasp goal on numpy and torch."""

import numpy as np
import pytest
import torch

from nodeil.data.segment import segment_demo
from nodeil.experts import peg_feedback as pf
from nodeil.experts.feedback import action_lead_mm, make_feedback_env, run_feedback_episode
from nodeil.tasks import get_task, peg_insertion

N_EPISODES = 10
SEED0 = 30_000


@pytest.fixture(scope="module")
def task():
    return get_task("peg_insertion")


@pytest.fixture(scope="module")
def episodes(task):
    env = make_feedback_env(task, 400)
    eps = [run_feedback_episode(task, env, SEED0 + i, 300) for i in range(N_EPISODES)]
    noisy = [run_feedback_episode(task, env, SEED0 + 100 + i, 300, action_noise=0.0025) for i in range(4)]
    env.close()
    return eps, noisy


def test_feedback_expert_succeeds_on_fresh_seeds(episodes):
    clean, noisy = episodes
    assert np.mean([ep.success for ep in clean]) >= 0.9, [ep.metrics for ep in clean if not ep.success]
    assert np.mean([ep.success for ep in noisy]) >= 0.75
    # the episode ends at the first success, with the peg head inside the hole
    assert all(ep.metrics["translation_error_m"] < 0.005 for ep in clean if ep.success)


def test_action_is_a_function_of_the_state_alone(task, episodes):
    vel = task.part_slice("tcp_velocity")
    for ep in episodes[0][:2] + episodes[1][:1]:  # noisy demos too: their labels are the expert's own
        for x, u in zip(ep.states[:-1], ep.actions):
            np.testing.assert_array_equal(pf.expert_action(task, x), u)
            x0 = x.copy()
            x0[vel] = 0.0  # the learned policy does not see the TCP velocity
            np.testing.assert_array_equal(pf.expert_action(task, x0), u)


def test_steps_are_bounded_and_command_lead_is_small(task, episodes):
    tcp = task.part_slice("tcp_pose")
    leads = np.concatenate([action_lead_mm(task, ep.states, ep.actions) for ep in episodes[0]])
    assert leads.mean() < 10.0 and np.percentile(leads, 95) < 13.0
    for ep in episodes[0]:
        step = np.linalg.norm(task.denormalize_pos(ep.actions[:, :3]) - ep.states[:-1, tcp][:, :3], axis=1)
        assert step.max() <= pf.MAX_POS_STEP + 1e-9  # below evaluate.max_tcp_step: the clamp costs nothing


def test_four_skills_the_insert_entered_by_its_state_rule_and_one_closed_stretch(task, episodes):
    assert task.skills == ("reach", "grasp", "reach_target", "insert")
    for ep in episodes[0]:
        bounds = segment_demo(task, ep.states, ep.actions, 2e-4, 0.02)
        assert len(bounds) == 4 and all(e - s >= 2 for s, e in bounds), bounds
        # the insert begins at the first state the rule accepts: the head near the hole's axis,
        # within INSERT_RADIUS of the standoff point or past it
        ins0 = bounds[3][0]
        assert task.enters(3, ep.states[ins0]) and not task.enters(3, ep.states[ins0 - 1])
        g = peg_insertion.peg_geometry(task, ep.states[ins0])
        assert np.linalg.norm(np.asarray(g["head_in_hole"])[1:]) < peg_insertion.INSERT_RADIUS
        # the exit rule (back to the carry) never holds on a demo: segment_demo would refuse it
        assert not any(task.leaves(3, x) for x in ep.states[ins0:])
        closes = np.flatnonzero(ep.actions[:, -1] < 0)
        assert closes[0] == bounds[0][1] - 1 and np.all(ep.actions[closes[0]:, -1] < 0)


def test_holding_and_empty_grasp_read_from_the_state(task, episodes):
    ep = episodes[0][0]
    op = task.part_slice("gripper_opening")
    assert not task.holding(ep.states[0]) and not task.empty_grasp(ep.states[0])
    assert task.holding(ep.states[-1])  # inserted: still in hand
    e = ep.states[-1].copy()
    e[op] = 0.0
    assert task.empty_grasp(e) and not task.holding(e)
    assert pf.expert_action(task, e)[-1] > 0  # closed on nothing: the expert opens again


def test_grasp_goal_matches_the_expert_and_works_on_torch(task, episodes):
    for ep in episodes[0][:3]:
        x = ep.states[0]
        gp, gq = pf.grasp_pose(peg_insertion.peg_geometry(task, x))
        g = task.goal(x, 0)
        np.testing.assert_allclose(g[:3], gp, atol=1e-9)
        assert abs(abs(float(np.dot(g[3:], gq))) - 1.0) < 1e-6  # the stored quaternion is float32-unit
        np.testing.assert_allclose(task.goal(torch.tensor(x), 0).numpy(), g, atol=1e-12)
        np.testing.assert_allclose(task.goal(torch.tensor(x), 2).numpy(), task.goal(x, 2), atol=1e-12)


class _ExpertPolicy:
    """The expert behind the policy interface: an oracle for the evaluation harness."""

    def __init__(self, task):
        self.task = task

    def act(self, x, skill):
        return pf.expert_action(self.task, x)

    def plan(self, x, skill, steps=None):
        return pf.expert_action(self.task, x)[None]


def test_skill_only_evaluation_scores_the_expert_one_on_every_skill(task):
    from nodeil.evaluate.rollout import RolloutOptions, rollout
    from nodeil.evaluate.skill_eval import evaluate_skills, skill_success

    opts = RolloutOptions(max_steps=300, settle_tol=2e-4, threshold=0.02, max_tcp_step=0.02,
                          switch_signal="plan_majority", stall_steps=40)
    recs = evaluate_skills(task, _ExpertPolicy(task), [SEED0 + 50, SEED0 + 51], opts)
    assert skill_success(recs, 4) == {"skill0_success": 1.0, "skill0_episodes": 2, "skill1_success": 1.0,
                                      "skill1_episodes": 2, "skill2_success": 1.0, "skill2_episodes": 2,
                                      "skill3_success": 1.0, "skill3_episodes": 2}
    # and the chained rollout of the same oracle: success, held grasp, the whole skill chain
    env = make_feedback_env(task, 400)
    rec = rollout(task, env, _ExpertPolicy(task), SEED0 + 50, opts)
    env.close()
    assert rec.success == 1.0 and rec.failure == "success" and rec.grasp_held == 1.0 and rec.max_skill == 3
