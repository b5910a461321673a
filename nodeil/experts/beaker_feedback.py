"""State-feedback expert for Beaker Filling: every action is a function of the state vector x alone.

Phases come from x (nodeil.experts.feedback explains why); each step's target is at most
MAX_POS_STEP / MAX_ROT_STEP from the current TCP pose (``step_towards``):

* carry (cup upright, TCP farther than SWITCH_DIST from the pre-pour point): step towards the
  pre-pour pose at a speed that falls with the remaining distance (CARRY_GAIN x distance, between
  CARRY_MIN_STEP and MAX_POS_STEP), the TCP orientation held at the pre-pour (upright-cup) one;
* pour (within SWITCH_DIST of the pre-pour point, or the cup already tilted past TILT_ON): read
  the cup's tilt theta from the TCP quaternion (relative to the pre-pour orientation, about the
  world x axis) and command the pose the pre-pour pose takes when turned by theta + dtheta about
  the lip (the lip point is fixed by the pre-pour pose); dtheta(theta) ramps up from POUR_MIN_STEP
  at the upright cup, is capped at POUR_MAX_STEP, and ramps down again towards the pouring angle:
  a minimum-jerk-like profile written as a feedback on the tilt;
* hold: once theta reaches the pouring angle the target is the pour-end pose itself (theta +
  dtheta clipped at POUR_ANGLE), held until the task's success ends the episode.

SWITCH_DIST equals the segmentation's distance threshold (0.02 m), so the "distance" rule
labels the carry / pour boundary exactly where the expert changes phase. The tcp_velocity part
of x is never read.

Measured (run_feedback_episode, pd_ee_pose, 20 fresh seeds 20000-20009 and 31000-31009): 20/20
successes, all spheres in (fill 1.0), 75.5 steps on average (carry 17-45, pour 46-50 incl. the
hold); command lead 6.0 mm mean, 9.9 mm p95. The pd_ee_pose TCP covers ~40 % of the commanded
step per control step, so the carry runs at ~6 mm/step and the pour at ~4 deg/step; the spheres
only start to leave the cup at ~104 deg, inside the slow ramp-down.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nodeil.experts.steps import step_towards
from nodeil.tasks.base import Task
from nodeil.tasks.beaker_filling import BeakerFilling
from nodeil.tasks.geometry import quat_conj, quat_mul, quat_rotate

#: the task whose expert this is (nodeil.experts.feedback finds it by this)
TASK = BeakerFilling

GRIPPER_CLOSED = -1.0
MAX_POS_STEP = 0.015  # m per control step
MAX_ROT_STEP = 0.18  # rad per control step (10.3 deg)
#: carry: commanded step = CARRY_GAIN x remaining distance, clipped to [CARRY_MIN_STEP, MAX_POS_STEP]
CARRY_GAIN = 0.3
CARRY_MIN_STEP = 0.004
#: the carry hands over to the pour this close to the pre-pour point (= segmentation threshold)
SWITCH_DIST = 0.02
#: a cup tilted past this counts as pouring wherever the TCP is (the pour moves it off the point)
TILT_ON_DEG = 2.0
#: pour: tilt increment per step (deg) as a function of the current tilt
POUR_MIN_STEP_DEG = 1.5
POUR_MAX_STEP_DEG = 10.0
POUR_RAMP_UP_DEG = 15.0  # the increment reaches its cap this far into the pour
POUR_RAMP_DOWN_DEG = 25.0  # and falls back to the minimum over the last this many degrees


def _pour_angle() -> float:
    from nodeil.tasks.beaker_filling import POUR_ANGLE_DEG

    return float(POUR_ANGLE_DEG)


def _lip_in_tcp() -> np.ndarray:
    """The cup's pour lip in the TCP frame (a constant of the mount)."""
    import sapien

    from nodeil.envs.beaker_filling import CUP_IN_TCP
    from nodeil.tasks.beaker_filling import LIP_IN_CUP

    return np.asarray((CUP_IN_TCP * sapien.Pose(p=LIP_IN_CUP)).p, dtype=float)


_LIP_IN_TCP: np.ndarray | None = None


def _quat_x(angle: float) -> np.ndarray:
    return np.array([np.cos(angle / 2), np.sin(angle / 2), 0.0, 0.0])


def beaker_geometry(task: Task, x: np.ndarray) -> dict[str, Any]:
    """Named quantities the expert (and failure traces) read from x."""
    global _LIP_IN_TCP
    if _LIP_IN_TCP is None:
        _LIP_IN_TCP = _lip_in_tcp()
    tcp = x[task.part_slice("tcp_pose")]
    pre = x[task.part_slice("prepour_pose")]
    pre_p, pre_q = pre[:3], pre[3:7] / np.linalg.norm(pre[3:7])
    tcp_q = tcp[3:7] / np.linalg.norm(tcp[3:7])
    rel = quat_mul(tcp_q, quat_conj(pre_q))  # world-frame rotation from the upright cup
    if rel[0] < 0:
        rel = -rel
    tilt = 2.0 * float(np.arctan2(rel[1], rel[0]))  # signed angle about world x
    lip = pre_p + quat_rotate(pre_q, _LIP_IN_TCP)
    return {"tcp_p": tcp[:3], "tcp_q": tcp_q, "pre_p": pre_p, "pre_q": pre_q, "lip": lip,
            "tilt_deg": float(np.degrees(tilt)), "dist_pre": float(np.linalg.norm(tcp[:3] - pre_p)),
            "fill": float(x[task.part_slice("fill_fraction")][0])}


def pouring(task: Task, x: np.ndarray) -> bool:
    """The phase read from x: near the pre-pour point or already tilted."""
    return _pouring(beaker_geometry(task, x))


def _pouring(g: dict[str, Any]) -> bool:
    return bool(g["dist_pre"] < SWITCH_DIST or g["tilt_deg"] > TILT_ON_DEG)


def tilt_increment_deg(tilt_deg: float) -> float:
    """Per-step tilt increment (deg) at the current tilt: ramp up, cruise, ramp down."""
    end = _pour_angle()
    up = POUR_MIN_STEP_DEG + (POUR_MAX_STEP_DEG - POUR_MIN_STEP_DEG) * max(tilt_deg, 0.0) / POUR_RAMP_UP_DEG
    down = POUR_MIN_STEP_DEG + (POUR_MAX_STEP_DEG - POUR_MIN_STEP_DEG) * max(end - tilt_deg, 0.0) / POUR_RAMP_DOWN_DEG
    return float(min(POUR_MAX_STEP_DEG, up, down))


def pose_at_tilt(g: dict[str, Any], tilt_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """The pre-pour TCP pose turned by ``tilt_deg`` about the world x axis through the lip."""
    r = _quat_x(np.radians(tilt_deg))
    lip = np.asarray(g["lip"])
    p = lip + quat_rotate(r, np.asarray(g["pre_p"]) - lip)
    q = quat_mul(r, np.asarray(g["pre_q"]))
    return p, q


def expert_action(task: Task, x: np.ndarray) -> np.ndarray:
    g = beaker_geometry(task, x)
    if not _pouring(g):
        step = float(np.clip(CARRY_GAIN * g["dist_pre"], CARRY_MIN_STEP, MAX_POS_STEP))
        return step_towards(task, x, g["pre_p"], g["pre_q"], GRIPPER_CLOSED, step, MAX_ROT_STEP)
    theta = max(g["tilt_deg"], 0.0)
    target = min(theta + tilt_increment_deg(theta), _pour_angle())
    p, q = pose_at_tilt(g, target)
    return step_towards(task, x, p, q, GRIPPER_CLOSED, MAX_POS_STEP, MAX_ROT_STEP)
