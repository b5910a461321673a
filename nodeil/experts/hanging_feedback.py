"""State-feedback expert for Hanging: every action is a function of the state vector x alone.

Phases come from x (``nodeil.experts.feedback`` explains why), each a target pose the TCP steps
towards by at most MAX_POS_STEP / MAX_ROT_STEP per control step (``step_towards``). The TCP
orientation target is always the release orientation (pointing down, yawed with the rod, read
from ``rod_pose``), so the strip is turned across the rod while it is carried.

* released (the ``released`` flag): gripper open, back off to RETREAT above the release point and
  hold there while the strip settles (the towel no longer follows the TCP);
* held, TCP not yet over the rod (horizontal distance to ``carry_point`` above DESCEND_XY_TOL, or
  higher than the carry point): carry to ``carry_point`` (high above the rod: the drooping ends
  clear it); a TCP that is low (below the corridor's top) off the corridor rises steeply
  first (LOW_XY_SHARE; never met from the task's high start poses). The corridor test makes the TCP pass
  within ~15 mm of the carry point, so the "distance" segmentation rule (threshold 20 mm) always
  ends the carry skill;
* held, over the rod and at most carry height: descend onto ``release_point``, slowing down
  near it (the step shrinks with the remaining distance, so the strip arrives without swinging).
  Once CORRIDOR_DEPTH below the carry point the corridor widens (LOWER_XY_TOL, LOWER_ROT_TOL_DEG),
  so a small deviation keeps lowering (the target steers it back) rather than going back up;
* held, within RELEASE_TOL of ``release_point`` and yaw aligned: open the gripper (this releases
  the strip: the env unlocks the hold on the step whose command opens). That is inside the
  segmentation threshold, so the release always falls in the release skill, and it is a plain
  function of (tcp_pose - release_point) for a learned policy.

``tcp_velocity`` is never read (a learned policy does not see it).
"""

from __future__ import annotations

import numpy as np

from nodeil.experts.steps import step_towards
from nodeil.tasks.base import Task
from nodeil.tasks.geometry import quat_angle_deg, quat_mul
from nodeil.tasks.hanging import Hanging

#: the task whose expert this is (nodeil.experts.feedback finds it by this)
TASK = Hanging

MAX_POS_STEP = 0.015  # m per control step
MAX_ROT_STEP = 0.10  # rad per control step
DESCEND_XY_TOL = 0.01  # over the rod: horizontal TCP distance to the carry point below this
DESCEND_Z_MARGIN = 0.01  # ... and the TCP at most this far above the carry point
DESCEND_ROT_TOL_DEG = 5.0
CORRIDOR_DEPTH = 0.02  # m below the carry point: from here on the wider tolerances below apply
LOWER_XY_TOL = 0.03
LOWER_ROT_TOL_DEG = 10.0
LOW_XY_SHARE = 0.3  # carrying from below the corridor's top: horizontal share of the move (mostly up;
# not straight up: at the edge of the arm's reach rising alone can stall)
DESCEND_GAIN = 0.35  # descent step = this fraction of the remaining distance (capped, floored)
DESCEND_MIN_STEP = 0.003
RELEASE_TOL = 0.006  # m: open once the TCP is this close to the release point
RELEASE_ROT_TOL_DEG = 3.0
RETREAT = 0.04  # m above the release point after the release

TCP_DOWN = np.array([0.0, 1.0, 0.0, 0.0])


def hanging_geometry(task: Task, x: np.ndarray) -> dict:
    """Named quantities the expert (and failure analysis) read from x."""
    tcp = x[task.part_slice("tcp_pose")]
    rod = x[task.part_slice("rod_pose")]
    carry = x[task.part_slice("carry_point")]
    release = x[task.part_slice("release_point")]
    q_rel = quat_mul(rod[3:7], TCP_DOWN)  # pointing down, yawed with the rod (rod_pose is yaw only)
    return {"tcp_p": tcp[:3], "tcp_q": tcp[3:7], "carry": carry, "release": release, "q_rel": q_rel,
            "released": bool(x[task.part_slice("released")][0] > 0.5),
            "rot_err_deg": float(quat_angle_deg(q_rel, tcp[3:7]))}


def phase(task: Task, x: np.ndarray) -> str:
    """carry / lower / release / wait, from x alone."""
    g = hanging_geometry(task, x)
    if g["released"]:
        return "wait"
    tcp_p = g["tcp_p"]
    if (float(np.linalg.norm(tcp_p - g["release"])) < RELEASE_TOL and g["rot_err_deg"] < RELEASE_ROT_TOL_DEG):
        return "release"
    # entering the descent (near carry height) needs the tight tolerances, so the carry skill's
    # segmentation threshold is always met; once below it, a wider corridor keeps lowering (the
    # descent steers the error back to zero) instead of flipping back to carrying on a small
    # deviation (a learned policy's, say)
    entered = tcp_p[2] < g["carry"][2] - CORRIDOR_DEPTH
    xy_tol, rot_tol = (LOWER_XY_TOL, LOWER_ROT_TOL_DEG) if entered else (DESCEND_XY_TOL, DESCEND_ROT_TOL_DEG)
    over = float(np.linalg.norm((tcp_p - g["carry"])[:2])) < xy_tol
    low_enough = tcp_p[2] <= g["carry"][2] + DESCEND_Z_MARGIN
    if over and low_enough and g["rot_err_deg"] < rot_tol:
        return "lower"
    return "carry"


def expert_action(task: Task, x: np.ndarray) -> np.ndarray:
    g = hanging_geometry(task, x)
    ph = phase(task, x)
    if ph == "wait":
        return step_towards(task, x, g["release"] + np.array([0.0, 0.0, RETREAT]), g["q_rel"], +1.0,
                            MAX_POS_STEP, MAX_ROT_STEP)
    if ph == "release":
        return step_towards(task, x, g["release"], g["q_rel"], +1.0, MAX_POS_STEP, MAX_ROT_STEP)
    if ph == "lower":
        d = float(np.linalg.norm(g["release"] - g["tcp_p"]))
        step = min(MAX_POS_STEP, max(DESCEND_MIN_STEP, DESCEND_GAIN * d))
        return step_towards(task, x, g["release"], g["q_rel"], -1.0, step, MAX_ROT_STEP)
    target = np.asarray(g["carry"], float).copy()
    if g["tcp_p"][2] < target[2] - CORRIDOR_DEPTH:  # low and off the corridor: rise steeply, clear of the rod
        target[:2] = g["tcp_p"][:2] + LOW_XY_SHARE * (target[:2] - g["tcp_p"][:2])
    return step_towards(task, x, target, g["q_rel"], -1.0, MAX_POS_STEP, MAX_ROT_STEP)
