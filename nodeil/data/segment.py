"""Skill decoupling (paper Sec. IV-B): one rule applied offline to demos and online during MPC.

* ``gripper`` rule (tasks with grasping): skill 0 (reach) lasts up to and including the step
  whose gripper command first switches to closed (psi = -1); skill 1 (grasp) lasts while the
  fingers are still closing (opening changes by more than ``settle_tol`` per step); the rest is
  skill 2 (reach target). Later skills are entered by state rules (``task.entry_rules``, like the
  distance rule): Kits Assembling's place (the piece near its pocket) and release (the piece
  rests in it, ``task.release_ready(x)``). A closed gripper that
  holds nothing (``task.empty_grasp(x)``: finger opening ~ 0) is not a grasp: from skill 1 or 2 the
  tracker goes back to skill 0, so the reach policy re-opens and tries again instead of "carrying" air.
* ``distance`` rule (tasks without grasping): skill k ends once the TCP is within ``threshold``
  of skill k's target position (``task.goal(x, k)[:3]``).

``SkillTracker`` is the online form: it sees the same per-step signals the offline rule sees, so
the skill a rollout is in at step t is the one a demo would be labelled with at step t.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nodeil.tasks.base import Task


@dataclass
class SkillTracker:
    """The segmentation rule as a state machine, stepped identically over demos and rollouts.

    Per step t: ``observe(x_t)`` applies the state-based transitions and returns the skill of
    step t; the skill's action is chosen; ``commanded(psi_t)`` applies the action-based
    transition, effective from step t + 1. So the step whose command first closes the gripper is
    the reach skill's last step: the reach policy itself learns when to close (a label on its
    own first action), instead of that moment belonging to the grasp skill it cannot see.
    """

    task: Task
    settle_tol: float
    threshold: float
    #: online: consecutive closed-gripper commands before reach hands over (1 = the demos' rule)
    patience: int = 1
    skill: int = 0
    #: how often an empty grasp sent the tracker back to skill 0
    regrasps: int = 0
    #: how often an exit rule (Task.exit_rules) sent the tracker back one skill
    exits: int = 0
    _prev_opening: float | None = None
    _closed_count: int = 0

    def observe(self, x: np.ndarray) -> int:
        n = len(self.task.skills)
        if self.task.segmentation_rule == "gripper":
            opening = float(x[self.task.part_slice("gripper_opening")][0])
            if self.skill >= 1 and self.task.empty_grasp(x):
                self.skill, self._closed_count, self._prev_opening = 0, 0, None
                self.regrasps += 1
                return 0
            if (self.skill == 1 and self._prev_opening is not None
                    and abs(opening - self._prev_opening) < self.settle_tol):
                self.skill = 2
            if self.skill >= 3 and self.task.leaves(self.skill, x):
                self.skill -= 1  # the precondition is lost: back to the skill that leads into it
                self.exits += 1
            # later skills entered by a state rule (task.entry_rules: Kits' place, then release);
            # a state may satisfy several at once (a piece already resting in the pocket)
            while 2 <= self.skill < n - 1 and self.task.enters(self.skill + 1, x):
                self.skill += 1
            self._prev_opening = opening
        else:
            while self.skill < n - 1:
                target = self.task.goal(x, self.skill)[:3]
                if np.linalg.norm(x[self.task.part_slice("tcp_pose")][:3] - target) >= self.threshold:
                    break
                self.skill += 1
        return min(self.skill, n - 1)

    def commanded(self, psi: float) -> None:
        if self.task.segmentation_rule != "gripper":
            return
        self._closed_count = self._closed_count + 1 if psi < 0 else 0
        if self.skill == 0 and self._closed_count >= self.patience:
            self.skill = 1
            self._prev_opening = None  # the grasp lasts at least until the fingers are seen moving


def segment_demo(task: Task, states: np.ndarray, actions: np.ndarray, settle_tol: float, threshold: float,
                 min_steps: int = 2) -> list[tuple[int, int]]:
    """Skill boundaries of one demo: [(start, end)] per skill, step indices [start, end) into actions."""
    tracker = SkillTracker(task, settle_tol, threshold)
    labels = []
    for t in range(len(actions)):
        labels.append(tracker.observe(states[t]))
        tracker.commanded(float(actions[t, -1]))
        if tracker.exits:
            # skills must be contiguous stretches of the demo; an exit rule is an online recovery
            raise ValueError(f"step {t}: the exit rule of skill {labels[-1] + 1} ({task.skills[labels[-1] + 1]}) holds "
                             "on a demo; widen the task's exit rule (Task.exit_rules) or check the expert")
    labels_arr = np.asarray(labels)
    bounds = []
    for k in range(len(task.skills)):
        idx = np.flatnonzero(labels_arr == k)
        if len(idx) < min_steps:
            raise ValueError(f"skill {k} ({task.skills[k]}) has {len(idx)} steps (< {min_steps}): "
                             f"the demo does not show this skill; check the expert or the segmentation params")
        bounds.append((int(idx[0]), int(idx[-1]) + 1))
    return bounds


def make_splits(n_demos: int, n_splits: int, train_fraction: float, val_fraction: float, seed: int) -> list[dict]:
    """Seeded random splits of demo indices: train (minus a validation hold-out), val, test."""
    rng = np.random.default_rng(seed)
    n_train = int(round(n_demos * train_fraction))
    splits = []
    for k in range(n_splits):
        perm = rng.permutation(n_demos)
        train, test = perm[:n_train], perm[n_train:]
        n_val = int(round(len(train) * val_fraction))
        splits.append({"split": k, "train": sorted(int(i) for i in train[n_val:]),
                       "val": sorted(int(i) for i in train[:n_val]), "test": sorted(int(i) for i in test)})
    return splits
