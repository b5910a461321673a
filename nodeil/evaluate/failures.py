"""Why an episode failed: one label per episode, from what the rollout observed step by step.

A success rate alone hides how a method fails ("reached the grasp skill" once counted grippers
closing on air). Every rollout keeps an ``EpisodeTrace`` of state-based facts (was the object
ever held, was an empty grasp seen, which skill it got to, did it stall) and ``classify`` turns
it into one label. The labels are task-agnostic; grasping tasks use the grasp facts, the others
the skill chain.
"""

from __future__ import annotations

from dataclasses import dataclass

#: consecutive steps the task's ``holding(x)`` must hold before a grasp counts as held
HELD_MIN_STEPS = 5

SUCCESS = "success"
DIVERGED = "sim_diverged"
NEVER_CLOSED = "never_grasped"
GRASPED_AIR = "grasped_air"
DROPPED = "dropped"
HELD_NOT_PLACED = "held_not_placed"


@dataclass
class EpisodeTrace:
    """State-based facts gathered while an episode runs (``observe`` once per step)."""

    grasping: bool
    n_skills: int
    max_skill: int = 0
    closed_commands: int = 0
    empty_grasps: int = 0
    held_run: int = 0
    longest_hold: int = 0
    holding_now: bool = False

    def observe(self, skill: int, holding: bool, empty: bool, psi: float) -> None:
        self.max_skill = max(self.max_skill, skill)
        self.closed_commands += int(psi < 0)
        self.empty_grasps += int(empty and self.closed_commands > 0)
        self.held_run = self.held_run + 1 if holding else 0
        self.longest_hold = max(self.longest_hold, self.held_run)
        self.holding_now = holding

    @property
    def grasp_held(self) -> bool:
        return self.longest_hold >= HELD_MIN_STEPS


def classify(trace: EpisodeTrace, success: bool, stalled: bool, diverged: bool, final_skill: int,
             skill_names: tuple[str, ...]) -> str:
    """One label: success, sim_diverged, and then for grasping tasks never_grasped / grasped_air /
    dropped / held_not_placed, for the others ``stalled_in_<skill>`` / ``timed_out_in_<skill>``
    (the skill the episode ended in). Grasping-task labels get a ``_stalled`` suffix when the
    episode ended at rest."""
    if success:
        return SUCCESS
    if diverged:
        return DIVERGED
    if trace.grasping:
        if trace.closed_commands == 0:
            label = NEVER_CLOSED
        elif not trace.grasp_held:
            label = GRASPED_AIR
        elif not trace.holding_now:
            label = DROPPED
        else:
            label = HELD_NOT_PLACED
        return label + ("_stalled" if stalled else "")
    name = skill_names[min(final_skill, len(skill_names) - 1)]
    return f"{'stalled' if stalled else 'timed_out'}_in_{name}"
