"""Segmentation rules on constructed trajectories, and the seeded splits."""

import numpy as np
import pytest

from nodeil.data.segment import SkillTracker, make_splits, segment_demo
from nodeil.tasks.peg_insertion import STANDOFF


def _trajectory(peg, opening, psi, insert_from=None):
    """States with the given finger openings; the peg's head (at the origin) is 1 m from the hole
    until step ``insert_from``, from then on at the standoff point on the hole's axis, where the
    insert skill's state rule (nodeil.tasks.peg_insertion.insert_ready) accepts it."""
    T = len(psi)
    states = np.zeros((T + 1, peg.state_dim))
    states[:, peg.part_slice("gripper_opening")] = np.asarray(opening)[:, None]
    hole = peg.part_slice("hole_pose")
    states[:, hole.start + 3] = 1.0  # identity orientation: hole frame = world frame
    states[:, hole.start] = 1.0
    if insert_from is not None:
        states[insert_from:, hole.start] = STANDOFF  # head (half-length 0) at x = -STANDOFF
    actions = np.zeros((T, 8))
    actions[:, -1] = psi
    return states, actions


def test_gripper_rule_on_a_constructed_trajectory(peg):
    # 5 open steps, then the command closes (step 5, the reach's last); the fingers close over
    # steps 6-8 and rest from step 9 on; the head reaches the standoff at step 11 (insert)
    psi = [1] * 5 + [-1] * 8
    opening = [0.08] * 6 + [0.06, 0.04, 0.0251, 0.025, 0.025, 0.025, 0.025, 0.025]
    states, actions = _trajectory(peg, opening, psi, insert_from=11)
    bounds = segment_demo(peg, states, actions, settle_tol=2e-4, threshold=0.02)
    assert bounds == [(0, 6), (6, 9), (9, 11), (11, 13)]
    # the insert rule is the only way into the insert skill: without it, that skill is missing
    states, actions = _trajectory(peg, opening, psi)
    with pytest.raises(ValueError, match="skill 3 \\(insert\\) has 0 steps"):
        segment_demo(peg, states, actions, 2e-4, 0.02)


def test_missing_skill_is_an_error(peg):
    states, actions = _trajectory(peg, [0.08] * 7, [1] * 6)  # never closes: no grasp, no reach-target
    with pytest.raises(ValueError, match="skill 1 \\(grasp\\) has 0 steps"):
        segment_demo(peg, states, actions, 2e-4, 0.02)


def test_insert_exit_rule_sends_the_tracker_back_to_the_carry_with_hysteresis(peg):
    psi = [1] * 4 + [-1] * 8
    opening = [0.08] * 5 + [0.05, 0.03, 0.03, 0.03, 0.03, 0.03, 0.03, 0.03]
    states, _ = _trajectory(peg, opening, psi, insert_from=10)
    hole_x = peg.part_slice("hole_pose").start
    tracker = SkillTracker(peg, 2e-4, 0.02)
    for t in range(len(psi)):
        tracker.observe(states[t])
        tracker.commanded(psi[t])
    assert tracker.skill == 3 and tracker.exits == 0
    x = states[-1].copy()
    # 50 mm before the standoff: outside the entry radius (40 mm), inside the exit radius (60 mm): stays
    x[hole_x] = STANDOFF + 0.05
    assert tracker.observe(x) == 3 and tracker.exits == 0
    # 70 mm: the head has left the standoff region; back to the carry, which does not re-enter at once
    x[hole_x] = STANDOFF + 0.07
    assert tracker.observe(x) == 2 and tracker.exits == 1
    x[hole_x] = STANDOFF + 0.05
    assert tracker.observe(x) == 2
    x[hole_x] = STANDOFF + 0.01
    assert tracker.observe(x) == 3


def test_a_demo_on_which_an_exit_rule_fires_is_refused(peg):
    psi = [1] * 4 + [-1] * 10
    opening = [0.08] * 5 + [0.05] + [0.03] * 9
    states, actions = _trajectory(peg, opening, psi, insert_from=10)
    states[13:, peg.part_slice("hole_pose").start] = STANDOFF + 0.07  # the head backs away, in a demo
    with pytest.raises(ValueError, match="exit rule of skill 3 \\(insert\\) holds on a demo"):
        segment_demo(peg, states, actions, 2e-4, 0.02)


def test_online_tracker_matches_offline_labels(peg):
    psi = [1] * 4 + [-1] * 8
    opening = [0.08] * 5 + [0.05, 0.03, 0.03, 0.03, 0.03, 0.03, 0.03, 0.03]
    states, actions = _trajectory(peg, opening, psi, insert_from=10)
    tracker = SkillTracker(peg, 2e-4, 0.02)
    online = []
    for t in range(len(psi)):
        online.append(tracker.observe(states[t]))
        tracker.commanded(psi[t])
    bounds = segment_demo(peg, states, actions, 2e-4, 0.02)
    offline = [k for k, (a, b) in enumerate(bounds) for _ in range(a, b)]
    assert online == offline


def test_splits_are_deterministic_disjoint_and_sized():
    a = make_splits(30, 5, 0.7, 0.15, seed=7)
    b = make_splits(30, 5, 0.7, 0.15, seed=7)
    assert a == b
    assert make_splits(30, 5, 0.7, 0.15, seed=8) != a
    for s in a:
        tr, va, te = set(s["train"]), set(s["val"]), set(s["test"])
        assert not (tr & va or tr & te or va & te)
        assert tr | va | te == set(range(30))
        assert len(tr) + len(va) == 21 and len(te) == 9 and len(va) == 3
    assert len({tuple(s["test"]) for s in a}) == 5  # five different splits


def test_stall_detector_needs_a_full_window_at_rest(peg):
    from nodeil.evaluate.rollout import _stalled

    x = np.zeros(peg.state_dim)
    history: list = []
    moving = [x + 0.01 * i for i in range(5)]
    assert not any(_stalled(peg, history, m, 3) for m in moving)
    results = [_stalled(peg, history, x + 0.0002 * (i % 2), 3) for i in range(5)]
    assert results == [False, False, True, True, True]  # the last 3 samples within 1 mm: stalled


def test_the_papers_segmentation_merges_the_insert_skill_into_the_carry(peg):
    """The ladder's segmentation_paper rung: the paper's gripper rule alone (reach, grasp, reach for the
    target) labels the same trajectory's first two skills alike and gives the carry the insert's steps;
    online, nothing sends the tracker back where the full task's insert exit rule would."""
    from nodeil.experiments.ladder import paper_skills

    paper = paper_skills(peg)
    psi = [1] * 5 + [-1] * 8
    opening = [0.08] * 6 + [0.06, 0.04, 0.0251, 0.025, 0.025, 0.025, 0.025, 0.025]
    states, actions = _trajectory(peg, opening, psi, insert_from=11)
    assert segment_demo(peg, states, actions, 2e-4, 0.02) == [(0, 6), (6, 9), (9, 11), (11, 13)]
    assert segment_demo(paper, states, actions, 2e-4, 0.02) == [(0, 6), (6, 9), (9, 13)]
    # without the insert rule the full task refuses this demo (no insert skill); the paper's rule takes it
    states, actions = _trajectory(peg, opening, psi)
    assert segment_demo(paper, states, actions, 2e-4, 0.02) == [(0, 6), (6, 9), (9, 13)]
    # a head backing away from the hole, where the full task's tracker exits the insert: no exit rule here
    states, actions = _trajectory(peg, opening, psi, insert_from=10)
    states[12:, peg.part_slice("hole_pose").start] = STANDOFF + 0.07
    tracker = SkillTracker(paper, 2e-4, 0.02)
    for t in range(len(psi)):
        tracker.observe(states[t])
        tracker.commanded(psi[t])
    assert tracker.skill == 2 and tracker.exits == 0
