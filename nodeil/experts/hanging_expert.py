"""Scripted privileged expert for Hanging, acting in pd_ee_pose (absolute TCP targets).

Carry: a minimum-jerk move from the start pose to ``carry_point`` (high enough above the rod that
the drooping strip clears it), turning the TCP yaw to lay the strip across the rod. Release: a
minimum-jerk descent onto ``release_point`` (the strip's middle just above the rod), a short pause
for the strip to stop swinging, then the gripper opens (which releases the strip, see
``HangingEnv``) while the TCP backs off upwards, and it holds there until the strip has settled.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nodeil.tasks.base import Task
from nodeil.tasks.geometry import slerp_unit
from nodeil.tasks.hanging import release_tcp_quat

# mean TCP speeds in m per control step (20 Hz); a min-jerk profile peaks at 1.9x its mean
CARRY_SPEED = 0.014  # 0.28 m/s: the strip swings, but it clears the rod by ~3 cm
DESCEND_SPEED = 0.010
PAUSE_STEPS = 3  # at release_point before opening
RETREAT = 0.05  # m straight up after the release
RETREAT_STEPS = 6
MAX_SETTLE_STEPS = 40
EXTRA_STEPS = 2  # steps recorded after the first success, so an open-loop replay has a margin


def _min_jerk(n: int) -> np.ndarray:
    s = np.arange(1, n + 1) / n
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def _segment(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray, speed: float,
             min_steps: int = 4) -> list[tuple[np.ndarray, np.ndarray]]:
    n = max(min_steps, int(np.ceil(np.linalg.norm(p1 - p0) / speed)))
    return [(p0 + s * (p1 - p0), slerp_unit(q0, q1, s)) for s in _min_jerk(n)]


def solve_hanging(task: Task, env: Any, seed: int) -> bool:
    """Run one expert episode on ``env`` (pd_ee_pose, possibly wrapped) from ``seed``; True on success."""
    env.reset(seed=seed)
    base = env.unwrapped
    x = task.state(env)
    tcp = x[task.part_slice("tcp_pose")]
    p0, q0 = tcp[:3], tcp[3:7]
    q_rel = task._aligned("action", release_tcp_quat(base.rod_yaw))
    carry, release = base.waypoints["carry_point"], base.waypoints["release_point"]

    def act(p: np.ndarray, q: np.ndarray, psi: float) -> None:
        env.step(task.env_action(env, np.concatenate([task.normalize_pos(p), q, [psi]])))

    for p, q in _segment(p0, carry, q0, q_rel, CARRY_SPEED, min_steps=8):
        act(p, q, -1.0)
    for p, q in _segment(carry, release, q_rel, q_rel, DESCEND_SPEED):
        act(p, q, -1.0)
    for _ in range(PAUSE_STEPS):
        act(release, q_rel, -1.0)
    up = release + np.array([0.0, 0.0, RETREAT])
    for p, q in _segment(release, up, q_rel, q_rel, 1.0, min_steps=RETREAT_STEPS):
        act(p, q, 1.0)
    for _ in range(MAX_SETTLE_STEPS):
        if task.metrics(env)["success"]:
            for _ in range(EXTRA_STEPS):
                act(up, q_rel, 1.0)
            return bool(task.metrics(env)["success"])
        act(up, q_rel, 1.0)
    return bool(task.metrics(env)["success"])
