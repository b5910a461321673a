"""Scripted privileged expert for Excavating, acting in pd_ee_pose.

It reads the waypoints from the state (nodeil.tasks.excavating) and moves the TCP along
min-jerk segments: approach (to the pre-dig point above the pool, scoop tilted front-down),
dig (diagonally into the bed, commanding the tip DIG_MARGIN + DIG_OVERSHOOT below the target
depth), drag (forward at depth, so spheres run into the scoop), lift (up to the lift point while tilting the scoop
back so the spheres stay in), then a short hold. Per-step displacements are capped so the PD
controller tracks the commands closely; that is what lets the hindsight TCP labels replay.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nodeil.tasks.excavating import DIG_PITCH_DEG, LIFT_PITCH_DEG, SCOOP_DEPTH, quat_to_matrix, scoop_quat
from nodeil.tasks.geometry import slerp_unit

#: max TCP displacement per control step (m) in each segment: fast in free space, slow in the bed
STEP_APPROACH, STEP_DIG, STEP_DRAG, STEP_SCOOP, STEP_LIFT = 0.012, 0.005, 0.005, 0.004, 0.008
#: max scoop rotation per control step (deg)
STEP_ROT_DEG = 4.0
#: the scoop tilts back about its cup's centre (scoop frame), not about the TCP: turning about the
#: TCP would swing the tip forward into the pool's wall
CUP_CENTRE = np.array([0.0, 0.0, SCOOP_DEPTH - 0.01])
DRAG_DX = 0.035  # forward drag at depth (m)
#: commanded below the dig goal (m; see excavating.DIG_MARGIN): the tip then reaches ~12 mm below
#: the target depth command-wise, which replays reliably despite the TCP's lag in the bed
DIG_OVERSHOOT = 0.008
#: after the drag the scoop tilts back (front edge up) while rising a little, before the lift,
#: so the spheres roll against its back wall instead of out of its open front
SCOOP_UP = np.array([0.01, 0.0, 0.02])
#: holds (steps) at the pre-dig point, at the dig point (the TCP lags in the bed) and at the end
SETTLE_PREDIG, SETTLE_DIG, HOLD_END = 2, 3, 4


def _segment(p0: np.ndarray, q0: np.ndarray, p1: np.ndarray, q1: np.ndarray, max_step: float,
             min_steps: int = 3, pivot: np.ndarray | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Min-jerk interpolation of the TCP from (p0, q0) to (p1, q1); the peak step is <= max_step.

    With ``pivot`` (a point in the scoop frame) that point moves on a straight line instead of
    the TCP, i.e. the rotation turns about it."""
    if pivot is not None:
        c0, c1 = p0 + quat_to_matrix(q0) @ pivot, p1 + quat_to_matrix(q1) @ pivot
        return [(c - quat_to_matrix(q) @ pivot, q) for c, q in _segment(c0, q0, c1, q1, max_step, min_steps)]
    dist = float(np.linalg.norm(p1 - p0))
    angle = float(np.degrees(2 * np.arccos(min(1.0, abs(float(np.dot(q0, q1)))))))
    # min-jerk peak speed is 1.875 x the mean speed
    n = max(min_steps, int(np.ceil(1.875 * max(dist / max_step, angle / STEP_ROT_DEG))))
    out = []
    for i in range(1, n + 1):
        s = i / n
        s = 10 * s**3 - 15 * s**4 + 6 * s**5
        out.append((p0 + s * (p1 - p0), slerp_unit(q0, q1, s)))
    return out


def plan(task: Any, x: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The TCP (position, wxyz quaternion) targets of one episode from the initial state x."""
    tcp = x[task.part_slice("tcp_pose")]
    pre, dig, lift = (x[task.part_slice(n)] for n in ("predig_point", "dig_point", "lift_point"))
    q_start, q_dig, q_lift = tcp[3:7], scoop_quat(DIG_PITCH_DEG), scoop_quat(LIFT_PITCH_DEG)
    dig = dig - np.array([0.0, 0.0, DIG_OVERSHOOT])
    drag = dig + np.array([DRAG_DX, 0.0, 0.0])
    traj = _segment(tcp[:3], q_start, pre, q_dig, STEP_APPROACH)
    traj += [(pre, q_dig)] * SETTLE_PREDIG
    traj += _segment(pre, q_dig, dig, q_dig, STEP_DIG)
    traj += [(dig, q_dig)] * SETTLE_DIG
    traj += _segment(dig, q_dig, drag, q_dig, STEP_DRAG)
    # the cup centre rises by SCOOP_UP while the scoop tilts back
    scooped = drag + quat_to_matrix(q_dig) @ CUP_CENTRE + SCOOP_UP - quat_to_matrix(q_lift) @ CUP_CENTRE
    traj += _segment(drag, q_dig, scooped, q_lift, STEP_SCOOP, pivot=CUP_CENTRE)
    traj += _segment(scooped, q_lift, lift, q_lift, STEP_LIFT)
    traj += [(lift, q_lift)] * HOLD_END
    return traj


def solve_excavating(task: Any, env: Any, seed: int) -> bool:
    """Run the scripted expert from ``seed``; True when the episode's success (depth) was reached."""
    env.reset(seed=seed)
    x = task.state(env)
    for p, q in plan(task, x):
        u = np.concatenate([task.normalize_pos(p), task._aligned("action", q), [1.0]])
        env.step(task.env_action(env, u))
    return bool(task.metrics(env)["success"])
