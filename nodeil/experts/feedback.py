"""State-feedback experts: u_t = task.expert_action(x_t), run directly in the policies' action space.

Why: imitation needs demos whose action is a function of the state the policy sees. A
time-scripted planner (timed refinement moves; targets far ahead of a lagging pd_ee_pose TCP)
is not, and the learned skills could not redo their own training demos (issue 11). A feedback
expert reads nothing but the state vector x: its phase comes from x, and its target stays a
clipped step from the current TCP, so the lead of the command over where the TCP gets stays
small and ``same state -> same action`` holds by construction
(tests/test_feedback_{peg,kits,beaker,excavating,hanging}.py:
``test_action_is_a_function_of_the_state_alone``).

Episodes are recorded as they run (pd_ee_pose, the policy's control mode): the stored states
are the ones the expert acted on, the stored actions the ones it sent. No relabelling, no replay.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nodeil.experts.recording import POLICY_CONTROL_MODE, Episode
from nodeil.tasks.base import Task
from nodeil.tasks.geometry import quat_mul, rotation_quat


def step_towards(task: Task, x: np.ndarray, p_target: np.ndarray, q_target: np.ndarray, gripper: float,
                 max_pos_step: float, max_rot_step: float) -> np.ndarray:
    """u (8,): a TCP target at most ``max_pos_step`` (m) / ``max_rot_step`` (rad) from x's TCP pose,
    on the way to (p_target, q_target wxyz); the position normalised as every action is."""
    from nodeil.tasks.geometry import align_quat_sign, slerp

    tcp = x[task.part_slice("tcp_pose")]
    delta = np.asarray(p_target, float) - tcp[:3]
    n = float(np.linalg.norm(delta))
    p = tcp[:3] + (delta * (max_pos_step / n) if n > max_pos_step else delta)
    q0 = tcp[3:7]
    q1 = align_quat_sign(np.asarray(q_target, float), q0)
    ang = 2.0 * float(np.arccos(np.clip(abs(np.dot(q0, q1)), -1.0, 1.0)))
    q = slerp(q0, q1, min(1.0, max_rot_step / ang)) if ang > 1e-9 else q1
    q = align_quat_sign(q, task.quat_refs["action"] if "action" in task.quat_refs else task.quat_refs["tcp_pose"])
    return np.concatenate([task.normalize_pos(p), q, [1.0 if gripper >= 0 else -1.0]])


def run_feedback_episode(task: Task, env: Any, seed: int, max_steps: int, action_noise: float = 0.0,
                         tail_steps: int = 0, rotation_noise: float = 0.0) -> Episode:
    """One expert episode from ``seed`` on a pd_ee_pose ``env``; ends at the first success (as a
    rollout does) or after ``max_steps``.

    ``tail_steps`` > 0: the expert acts on for that many steps past the first success, and the
    episode counts as a success only if it still is at the end. Tasks whose last skill is a
    release need this: the success comes one step after the gripper opens, so without a tail the
    release skill would be a single step, too short to segment or to learn.

    ``action_noise`` > 0 (m): the *executed* TCP target is the expert's plus Gaussian noise of that
    std per axis, while the *recorded* action stays the expert's own (DART, Laskey et al. 2017):
    the demos then visit the states just off the nominal path, labelled with how the expert steers
    back, which is what a closed-loop imitator needs once it drifts. ``rotation_noise`` > 0 (degrees)
    does the same for the target's orientation: a world-frame rotation whose rotation vector has
    that std per axis, drawn after the position's noise (so 0 leaves every draw, and every demo,
    as it was). Seeded by ``seed``."""
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    x = task.state(env)
    states, actions = [x], []
    m = task.metrics(env)
    tail_left = None
    for _ in range(max_steps + tail_steps):
        u = task.expert_action(x)
        executed = u
        if action_noise > 0:
            executed = u.copy()
            executed[:3] = task.normalize_pos(task.denormalize_pos(u[:3]) + rng.normal(0.0, action_noise, 3))
        if rotation_noise > 0:
            executed = executed.copy()
            executed[3:7] = quat_mul(rotation_quat(rng.normal(0.0, np.deg2rad(rotation_noise), 3)), u[3:7])
        info = env.step(task.env_action(env, executed))[-1]
        x = task.state(env)
        states.append(x)
        actions.append(u)
        m = task.metrics(env, info)
        if tail_left is None and m["success"]:
            tail_left = tail_steps
        if tail_left is not None:
            if tail_left == 0:
                break
            tail_left -= 1
        elif len(actions) >= max_steps:
            break
    return Episode(seed=seed, states=np.stack(states), actions=np.stack(actions) if actions else np.zeros((0, 8)),
                   success=bool(m["success"]), metrics=m)


def action_lead_mm(task: Task, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """(T,) distance (mm) between each commanded TCP position and the TCP position reached one step later."""
    tcp_next = states[1:, task.part_slice("tcp_pose")][:, :3]
    return 1000.0 * np.linalg.norm(task.denormalize_pos(actions[:, :3]) - tcp_next, axis=-1)


def make_feedback_env(task: Task, max_episode_steps: int) -> Any:
    return task.make_env(POLICY_CONTROL_MODE, max_episode_steps)
