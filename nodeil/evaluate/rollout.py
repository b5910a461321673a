"""Closed-loop evaluation: MPC rollouts from the initial states of test episodes.

At every control step: observe x (plus optional Gaussian noise, in units of each state
dimension's training std), update the skill by the segmentation rule, plan, apply u_0. An
episode ends at the first success or after ``max_steps``; its record holds the metrics at that
moment.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from nodeil.data.segment import SkillTracker
from nodeil.evaluate.failures import EpisodeTrace, classify
from nodeil.tasks.base import POLICY_CONTROL_MODE, Task


@dataclass
class EpisodeRecord:
    seed: int
    success: float
    translation_error_m: float
    rotation_error_deg: float
    length: int
    final_skill: int
    plan_ms: float
    #: the task's extra metrics at episode end (e.g. particles lifted), stored as ``extra_<name>``
    extra: dict[str, float] = field(default_factory=dict)
    #: the furthest skill entered (an empty grasp sends the tracker back, final_skill does not show it)
    max_skill: int = 0
    #: why it failed (nodeil.evaluate.failures.classify); "success" otherwise
    failure: str = ""
    #: grasping tasks: the object held (task.holding) for >= HELD_MIN_STEPS consecutive steps
    grasp_held: float = 0.0
    #: grasping tasks: closed-gripper steps on which the fingers held nothing
    empty_grasps: int = 0

    #: the metric keys every task returns; anything else a task's metrics() gives is an extra
    CORE = ("success", "translation_error_m", "rotation_error_deg")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.update({f"extra_{k}": v for k, v in d.pop("extra").items()})
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> EpisodeRecord:
        d = dict(d)
        extra = {k[len("extra_"):]: float(d.pop(k)) for k in list(d) if k.startswith("extra_")}
        if not isinstance(d.get("failure", ""), str):  # an empty CSV cell reads back as NaN
            d["failure"] = ""
        return EpisodeRecord(**d, extra=extra)


def clamp_tcp_target(task: Task, x: np.ndarray, u: np.ndarray, max_step: float) -> np.ndarray:
    """Limit the commanded TCP position to ``max_step`` metres from the current TCP (0 = off)."""
    if max_step <= 0:
        return u
    tcp = x[task.part_slice("tcp_pose")][:3]
    delta = task.denormalize_pos(u[:3]) - tcp
    n = float(np.linalg.norm(delta))
    if n <= max_step:
        return u
    out = u.copy()
    out[:3] = task.normalize_pos(tcp + delta * (max_step / n))
    return out


@dataclass(frozen=True)
class RolloutOptions:
    """How closed-loop episodes run; built once from params (evaluate + segment sections)."""

    max_steps: int
    settle_tol: float
    threshold: float
    max_tcp_step: float = 0.0
    switch_patience: int = 1
    switch_signal: str = "first_action"
    stall_steps: int = 0

    @staticmethod
    def from_params(p, demos: list) -> RolloutOptions:
        """The step limit is ``evaluate.max_steps_factor`` x the task's longest demo."""
        max_steps = int(p.evaluate.max_steps_factor * max(len(d.actions) for d in demos))
        return RolloutOptions(max_steps, p.segment.gripper_settle_tol, p.segment.distance_threshold,
                              p.evaluate.max_tcp_step, p.evaluate.switch_patience, p.evaluate.switch_signal,
                              p.evaluate.stall_steps)


#: a state entry this large (m, m/s, rad/s) means the simulation has blown up
DIVERGED_STATE = 100.0


def _stalled(task: Task, history: list[np.ndarray], x: np.ndarray, window: int) -> bool:
    """True once the TCP position and finger opening have stayed within 1 mm for ``window`` steps."""
    parts = [x[task.part_slice("tcp_pose")][:3]]
    if any(p.name == "gripper_opening" for p in task.state_parts):
        parts.append(x[task.part_slice("gripper_opening")])
    key = np.concatenate(parts)
    history.append(key)
    if len(history) <= window:
        return False
    del history[0]
    return float(np.abs(np.stack(history) - key).max()) < 1e-3


def policy_action(task: Task, policy, x: np.ndarray, skill: int, switch_signal: str) -> tuple[np.ndarray, float]:
    """The action to apply and the gripper command the skill tracker sees. With ``plan_majority``
    the reach skill of a gripper task hands over on the mean psi of the whole N-step plan (its
    last-step "close" is a one-step event that regression blurs); otherwise on u_0's psi."""
    if switch_signal == "plan_majority" and skill == 0 and task.segmentation_rule == "gripper":
        plan = policy.plan(x, skill)
        return plan[0], float(np.mean(plan[:, -1]))
    u = policy.act(x, skill)
    return u, float(u[-1])


def rollout(task: Task, env, policy, seed: int, opts: RolloutOptions, noise_sigma: float = 0.0, noise_seed: int = 0,
            frames: list | None = None) -> EpisodeRecord:
    env.reset(seed=seed)
    rng = np.random.default_rng(noise_seed)
    tracker = SkillTracker(task, opts.settle_tol, opts.threshold, patience=opts.switch_patience)
    plan_s, m, steps = 0.0, task.metrics(env), 0
    last_sane, diverged, stalled = m, False, False
    history: list[np.ndarray] = []
    trace = EpisodeTrace(grasping=task.segmentation_rule == "gripper", n_skills=len(task.skills))
    for step in range(1, opts.max_steps + 1):
        steps = step
        x = task.state(env)
        if not (np.isfinite(x).all() and np.abs(x).max() < DIVERGED_STATE):
            # the physics diverged (seen once: Hanging, a policy pressing the strip into the rod, state
            # -> 1e6 m -> NaN): a failed episode with the errors of its last sane state, marked, not a crash
            diverged = True
            break
        last_sane = m  # m is the metrics of the state x just checked
        obs = x + (rng.normal(0.0, noise_sigma, x.shape) * policy.state_std(tracker.skill) if noise_sigma > 0 else 0.0)
        t0 = time.perf_counter()
        skill = tracker.observe(obs)
        u, psi = policy_action(task, policy, obs, skill, opts.switch_signal)
        tracker.commanded(psi)
        plan_s += time.perf_counter() - t0
        trace.observe(skill, task.holding(x), task.empty_grasp(x), psi)
        info = env.step(task.env_action(env, clamp_tcp_target(task, x, u, opts.max_tcp_step)))[-1]
        if frames is not None:
            img = env.render()
            img = img.cpu().numpy() if hasattr(img, "cpu") else np.asarray(img)
            frames.append(img[0] if img.ndim == 4 else img)
        m = task.metrics(env, info)
        if m["success"]:
            break
        if opts.stall_steps and _stalled(task, history, x, opts.stall_steps):
            stalled = True
            break
    if diverged:
        m = {**last_sane, "success": 0.0, "sim_diverged": 1.0}
    return EpisodeRecord(seed=seed, success=m["success"], translation_error_m=m["translation_error_m"],
                         rotation_error_deg=m["rotation_error_deg"], length=steps, final_skill=tracker.skill,
                         plan_ms=1000 * plan_s / max(steps, 1),
                         extra={k: float(v) for k, v in m.items() if k not in EpisodeRecord.CORE},
                         max_skill=trace.max_skill, grasp_held=float(trace.grasp_held), empty_grasps=trace.empty_grasps,
                         failure=classify(trace, bool(m["success"]), stalled, diverged, tracker.skill, task.skills))


def evaluate_policy(task: Task, policy, seeds: list[int], opts: RolloutOptions, noise_sigma: float = 0.0,
                    noise_seed: int = 0, desc: str = "") -> list[EpisodeRecord]:
    from nodeil.pipeline.progress import bar

    env = task.make_env(POLICY_CONTROL_MODE, opts.max_steps + 10)
    try:
        return [rollout(task, env, policy, s, opts, noise_sigma, noise_seed + i)
                for i, s in enumerate(bar(seeds, desc=desc))]
    finally:
        env.close()


def aggregate(records: list[EpisodeRecord]) -> dict[str, float]:
    a = {k: float(np.mean([getattr(r, k) for r in records])) for k in
         ("success", "translation_error_m", "rotation_error_deg", "length", "plan_ms", "grasp_held")}
    for k in sorted({k for r in records for k in r.extra}):
        missing = 0.0 if k == "sim_diverged" else np.nan  # only diverged episodes carry the flag
        a[f"extra_{k}"] = float(np.mean([r.extra.get(k, missing) for r in records]))
    a["n_episodes"] = len(records)
    return {("success_rate" if k == "success" else k): v for k, v in a.items()}
