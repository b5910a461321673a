"""The failure breakdown on synthetic episodes, and the tracker's empty-grasp rule."""

import numpy as np
import pytest

from nodeil.data.segment import SkillTracker
from nodeil.evaluate.failures import HELD_MIN_STEPS, EpisodeTrace, classify

SKILLS = ("reach", "grasp", "reach_target")


def _trace(steps: list[tuple[int, bool, bool, float]], grasping: bool = True) -> EpisodeTrace:
    tr = EpisodeTrace(grasping=grasping, n_skills=3)
    for skill, holding, empty, psi in steps:
        tr.observe(skill, holding, empty, psi)
    return tr


@pytest.mark.parametrize(("steps", "stalled", "expected"), [
    ([(0, False, False, 1.0)] * 30, False, "never_grasped"),
    ([(0, False, False, 1.0)] * 10 + [(1, False, True, -1.0)] * 20, False, "grasped_air"),
    # held for fewer steps than the threshold: not a held grasp
    ([(0, False, False, 1.0)] * 5 + [(2, True, False, -1.0)] * (HELD_MIN_STEPS - 1) + [(2, False, True, -1.0)] * 5,
     False, "grasped_air"),
    ([(0, False, False, 1.0)] * 5 + [(2, True, False, -1.0)] * 20 + [(2, False, False, -1.0)] * 5, False, "dropped"),
    ([(0, False, False, 1.0)] * 5 + [(2, True, False, -1.0)] * 40, True, "held_not_placed_stalled"),
    ([(0, False, False, 1.0)] * 5 + [(2, True, False, -1.0)] * 40, False, "held_not_placed"),
])
def test_grasping_failures_are_classified(steps, stalled, expected):
    assert classify(_trace(steps), False, stalled, False, steps[-1][0], SKILLS) == expected


def test_success_and_divergence_take_precedence():
    tr = _trace([(0, False, False, 1.0)] * 3)
    assert classify(tr, True, True, False, 0, SKILLS) == "success"
    assert classify(tr, False, True, True, 0, SKILLS) == "sim_diverged"


def test_distance_task_failures_name_the_skill():
    tr = _trace([(0, False, False, 1.0)] * 3 + [(1, False, False, 1.0)] * 3, grasping=False)
    assert classify(tr, False, True, False, 1, ("carry", "pour")) == "stalled_in_pour"
    assert classify(tr, False, False, False, 0, ("carry", "pour")) == "timed_out_in_carry"


def test_empty_grasp_sends_the_tracker_back_to_reach(peg):
    x = np.zeros(peg.state_dim)
    tracker = SkillTracker(peg, 2e-4, 0.02)
    x[peg.part_slice("gripper_opening")] = 0.08
    assert tracker.observe(x) == 0
    tracker.commanded(-1.0)  # the reach closes the gripper: the grasp skill starts
    x[peg.part_slice("gripper_opening")] = 0.05
    assert tracker.observe(x) == 1
    x[peg.part_slice("gripper_opening")] = 0.0  # fully closed: nothing between the fingers
    assert peg.empty_grasp(x) and not peg.holding(x)
    assert tracker.observe(x) == 0
    assert tracker.regrasps == 1
