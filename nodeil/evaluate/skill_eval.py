"""Skill-only evaluation: hand a policy the expert's own state at a skill boundary, score that skill.

A chained success rate cannot say which skill is broken: a failed carry hides whether the insert
works. Here, for each skill k, the task's state-feedback expert (nodeil.experts.feedback.expert_action) runs
from the test episode's seed under the same skill tracker as a rollout until the tracker enters
skill k; from that state on the policy acts. Skill k counts as completed when the tracker moves
past it (the last skill: when the task succeeds) within ``opts.max_steps`` policy steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nodeil.data.segment import SkillTracker
from nodeil.evaluate.rollout import DIVERGED_STATE, RolloutOptions, clamp_tcp_target, policy_action
from nodeil.experts.feedback import expert_action
from nodeil.tasks.base import Task


@dataclass
class SkillRecord:
    seed: int
    skill: int
    completed: float
    policy_steps: int
    #: the expert never reached the boundary (the episode is not scored)
    expert_failed: bool = False


def skill_rollout(task: Task, env, policy, seed: int, skill: int, opts: RolloutOptions,
                  expert_max_steps: int = 600) -> SkillRecord:
    env.reset(seed=seed)
    tracker = SkillTracker(task, opts.settle_tol, opts.threshold, patience=opts.switch_patience)
    x = task.state(env)
    for _ in range(expert_max_steps):  # the expert's own path up to the boundary
        if tracker.observe(x) >= skill:
            break
        u = expert_action(task, x)
        tracker.commanded(float(u[-1]))
        env.step(task.env_action(env, u))
        x = task.state(env)
    else:
        return SkillRecord(seed, skill, 0.0, 0, expert_failed=True)
    last = skill == len(task.skills) - 1
    for step in range(1, opts.max_steps + 1):
        x = task.state(env)
        if not (np.isfinite(x).all() and np.abs(x).max() < DIVERGED_STATE):
            return SkillRecord(seed, skill, 0.0, step)
        k = tracker.observe(x)
        if k > skill and not last:
            return SkillRecord(seed, skill, 1.0, step)
        if k < skill:  # an empty grasp sent the tracker back: the skill failed
            return SkillRecord(seed, skill, 0.0, step)
        u, psi = policy_action(task, policy, x, k, opts.switch_signal)
        tracker.commanded(psi)
        info = env.step(task.env_action(env, clamp_tcp_target(task, x, u, opts.max_tcp_step)))[-1]
        if last and task.metrics(env, info)["success"]:
            return SkillRecord(seed, skill, 1.0, step)
    return SkillRecord(seed, skill, 0.0, opts.max_steps)


def evaluate_skills(task: Task, policy, seeds: list[int], opts: RolloutOptions) -> list[SkillRecord]:
    """Every skill of the task from every seed's expert boundary state."""
    from nodeil.tasks.base import POLICY_CONTROL_MODE

    env = task.make_env(POLICY_CONTROL_MODE, opts.max_steps + 700)
    try:
        return [skill_rollout(task, env, policy, s, k, opts) for k in range(len(task.skills)) for s in seeds]
    finally:
        env.close()


def skill_success(records: list[SkillRecord], n_skills: int) -> dict[str, float]:
    out: dict[str, float] = {}
    for k in range(n_skills):
        scored = [r for r in records if r.skill == k and not r.expert_failed]
        out[f"skill{k}_success"] = float(np.mean([r.completed for r in scored])) if scored else float("nan")
        out[f"skill{k}_episodes"] = len(scored)
    return out
