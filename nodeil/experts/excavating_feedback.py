"""State-feedback expert for Excavating: every action is a function of the state vector x alone.

The expert follows a path fixed by the waypoints in the state (nodeil.tasks.excavating), each
step a target pose at most MAX_POS_STEP / MAX_ROT_STEP from the current TCP pose
(nodeil.experts.steps.step_towards). The phase is read from x every step (no memory, no
step counter, no tcp_velocity):

* approach: to the pre-dig point (from above while still far from it in xy, so the scoop
  clears the pool's walls), turning the scoop to the dig attitude (front edge down by
  DIG_PITCH_DEG) on the way;
* dig: once within the segmentation threshold (2 cm) of the pre-dig point at the dig attitude,
  or on the dig path, or with the tip in the bed: above the bed down the line
  predig_point -> dig_point (continued DIG_EXTEND past it), its lateral error pulled back; in
  the bed straight at a point DIG_FWD in front of that line's end (pushed straight down the tip
  jams on the sphere lattice ~7 mm in). The target is DIG_LEAD ahead of the TCP: in the bed the
  TCP lags its target, a fixed short lead keeps the command a function of the state. The aim
  is ~11 mm past the target depth, so an imitator a few mm short of the expert still succeeds;
* drag: at the end of the dig line, forward at depth by DRAG_DX (spheres run into the scoop);
* lift: at the drag's end (or once the scoop is tilted back), the scoop tilts back about its
  cup's centre while rising a little, then rises to the lift point.

Evaluation (and demo recording, run_feedback_episode) end at the first success, i.e. while
digging: drag and lift only run when an episode goes on past it (then 6-10 spheres end up
lifted). Under the distance rule (nodeil.data.segment) a demo's "lift" skill is therefore the
last ~4-6 steps of the dig, from 2 cm before dig_point to the success.
"""

from __future__ import annotations

import numpy as np

from nodeil.experts.steps import step_towards
from nodeil.tasks.base import Task
from nodeil.tasks.excavating import (
    DIG_PITCH_DEG,
    LIFT_PITCH_DEG,
    POOL_INNER_HALF,
    SCOOP_DEPTH,
    SURFACE_HEIGHT,
    TIP_LOCAL,
    Excavating,
    quat_to_matrix,
    scoop_quat,
)
from nodeil.tasks.geometry import quat_angle_deg, slerp

#: the task whose expert this is (nodeil.experts.feedback finds it by this)
TASK = Excavating

MAX_POS_STEP = 0.015  # m per control step in free space
MAX_ROT_STEP = 0.12  # rad per control step
#: the approach's target is this much (m) above the pre-dig point while the TCP is at least
#: APPROACH_RISE_XY (m) from it in xy, descending linearly to it below that
APPROACH_RISE = 0.03
APPROACH_RISE_XY = 0.05
#: lead (m) of the dig target ahead of the TCP (above the bed: of its projection on the dig line),
#: of the drag target along the drag line; the lift's cup step
DIG_LEAD = 0.014
DRAG_LEAD = 0.008
LIFT_STEP = 0.012
#: the dig line goes on this far past dig_point (m): the tip aims DIG_MARGIN + ~0.8 * DIG_EXTEND
#: below the target depth, so an imitator a few mm short of the expert's depth still succeeds
DIG_EXTEND = 0.008
DRAG_DX = 0.035
#: the dig aims this far (m) in front of the dig line's end: pushed straight down, the scoop's
#: tip jams on the lattice ~7 mm into the bed; pushing forward too shoves the spheres ahead
DIG_FWD = 0.02
#: dig / drag path membership: lateral distance (m) to the path and scoop attitude error (deg)
PATH_TOL = 0.015
DRAG_TOL = 0.005
#: the tip counts as in the bed (dig phase) above the surface by less than this (m)
BED_ENTRY = 0.005
ATTITUDE_TOL_DEG = 12.0
#: segmentation threshold (nodeil.data.segment, distance rule): the dig starts inside it
PREDIG_RADIUS = 0.02
#: the scoop counts as tilted back (lifting) below this pitch (deg); the rest pose is 0 +- ~3
TILTED_BACK_DEG = -12.0
#: the scoop-back turn starts once the cup centre is within this (m, along x) of its place at
#: the drag's end; it rises by SCOOP_UP (m, world) at up to SCOOP_STEP per step while turning by
#: up to SCOOP_ROT_STEP (rad), and stays in that phase within SCOOP_TOL of the scoop point
DRAG_END_TOL = 0.01
SCOOP_UP = np.array([0.01, 0.0, 0.02])
SCOOP_STEP = 0.004
SCOOP_ROT_STEP = 0.1
SCOOP_TOL = 0.03
#: the scoop tilts back about its cup's centre (scoop frame), not about the TCP (that would
#: swing the tip forward into the pool's wall)
CUP_CENTRE = np.array([0.0, 0.0, SCOOP_DEPTH - 0.01])


def pitch_deg(q: np.ndarray) -> float:
    """How far (deg) the scoop's open front (TCP x axis) points below the horizontal."""
    x_axis = quat_to_matrix(q)[:, 0]
    return float(np.degrees(np.arcsin(np.clip(-x_axis[2], -1.0, 1.0))))


def excavating_geometry(task: Task, x: np.ndarray) -> dict:
    """Named quantities the expert (and failure analysis) read from x."""
    tcp = x[task.part_slice("tcp_pose")]
    pool = x[task.part_slice("pool_pose")]
    depth = float(x[task.part_slice("target_depth")][0])
    pre, dig, lift = (np.asarray(x[task.part_slice(n)], float) for n in ("predig_point", "dig_point", "lift_point"))
    u = (dig - pre) / max(np.linalg.norm(dig - pre), 1e-9)
    dig_end = dig + DIG_EXTEND * u
    drag_end = dig_end + np.array([DRAG_DX, 0.0, 0.0])
    surface = float(pool[2] + SURFACE_HEIGHT)
    tip = tcp[:3] + quat_to_matrix(tcp[3:7]) @ TIP_LOCAL
    return {"tcp_p": np.asarray(tcp[:3], float), "tcp_q": np.asarray(tcp[3:7], float), "pool_p": pool[:3],
            "target_depth": depth, "predig": pre, "dig": dig, "lift": lift, "dig_end": dig_end,
            "drag_end": drag_end, "surface": surface, "tip": tip, "tip_depth": surface - float(tip[2])}


def _project(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """(distance along a->b, its length, lateral distance) of p on the segment's line."""
    d = b - a
    length = float(np.linalg.norm(d))
    s = float((p - a) @ d / max(length, 1e-9))
    lateral = float(np.linalg.norm(p - a - s * d / max(length, 1e-9)))
    return s, length, lateral


def phase(task: Task, x: np.ndarray) -> str:
    """approach / dig / drag / lift, decided from x alone."""
    g = excavating_geometry(task, x)
    p, q = g["tcp_p"], g["tcp_q"]
    pitch = pitch_deg(q)
    if pitch < TILTED_BACK_DEG:
        return "lift"
    attitude_ok = float(quat_angle_deg(q, scoop_quat(DIG_PITCH_DEG))) < ATTITUDE_TOL_DEG
    # the scoop-back turn starts once the cup reaches the drag's end and stays near the scoop point
    cup = p + quat_to_matrix(q) @ CUP_CENTRE
    cup_drag_end = g["drag_end"] + quat_to_matrix(scoop_quat(DIG_PITCH_DEG)) @ CUP_CENTRE
    if (cup[0] >= cup_drag_end[0] - DRAG_END_TOL and np.linalg.norm(cup - cup_drag_end - SCOOP_UP) < SCOOP_TOL
            and pitch < DIG_PITCH_DEG + 5.0):
        return "lift"
    s_drag, l_drag, e_drag = _project(p, g["dig_end"], g["drag_end"])
    if not attitude_ok:
        return "approach"
    if -0.003 <= s_drag and e_drag < DRAG_TOL:
        return "drag"
    s_dig, l_dig, e_dig = _project(p, g["predig"], g["dig_end"])
    in_pool = bool(np.all(np.abs(g["tip"][:2] - g["pool_p"][:2]) < POOL_INNER_HALF))
    in_bed = in_pool and g["tip_depth"] > -BED_ENTRY and p[2] < g["predig"][2]
    if np.linalg.norm(p - g["predig"]) < PREDIG_RADIUS or (0.0 <= s_dig and e_dig < PATH_TOL) or in_bed:
        return "dig"
    return "approach"


def expert_action(task: Task, x: np.ndarray) -> np.ndarray:
    g = excavating_geometry(task, x)
    p, q = g["tcp_p"], g["tcp_q"]
    q_dig, q_lift = scoop_quat(DIG_PITCH_DEG), scoop_quat(LIFT_PITCH_DEG)
    ph = phase(task, x)
    if ph == "approach":
        # from above: far from the pre-dig point (in xy) the target is APPROACH_RISE above it, so the
        # scoop clears the pool's walls even from a low start pose
        xy = float(np.linalg.norm((g["predig"] - p)[:2]))
        target = g["predig"] + np.array([0.0, 0.0, APPROACH_RISE * min(1.0, xy / APPROACH_RISE_XY)])
        return step_towards(task, x, target, q_dig, 1.0, MAX_POS_STEP, MAX_ROT_STEP)
    if ph == "dig":
        # straight at the dig line's end, DIG_LEAD ahead of the TCP: in the bed the TCP slides
        # forward more easily than down, and aiming at the end point steepens the push
        if g["tip_depth"] < 0.0:  # above the bed: down the dig line, its lateral error pulled back
            a, b = g["predig"], g["dig_end"]
            s, length, _ = _project(p, a, b)
            aim = a + (b - a) * (float(np.clip(s + DIG_LEAD, 0.0, length)) / length)
        else:  # in the bed
            aim = g["dig_end"] + np.array([DIG_FWD, 0.0, 0.0])
        d = aim - p
        n = float(np.linalg.norm(d))
        target = p + (d * (DIG_LEAD / n) if n > DIG_LEAD else d)
        return step_towards(task, x, target, q_dig, 1.0, MAX_POS_STEP, MAX_ROT_STEP)
    if ph == "drag":
        a, b = g["dig_end"], g["drag_end"]
        s, length, _ = _project(p, a, b)
        s = float(np.clip(s + DRAG_LEAD, 0.0, length))
        return step_towards(task, x, a + (b - a) * (s / length), q_dig, 1.0, MAX_POS_STEP, MAX_ROT_STEP)
    # lift: first the scoop tilts back about its cup's centre, the cup rising a little (to the
    # scoop point), then the cup rises to its place at the lift point
    ang = float(np.radians(quat_angle_deg(q, q_lift)))
    q_next = slerp(q, q_lift, min(1.0, SCOOP_ROT_STEP / ang)) if ang > 1e-9 else q_lift
    cup = p + quat_to_matrix(q) @ CUP_CENTRE
    if pitch_deg(q) > LIFT_PITCH_DEG + 5.0:
        cup_goal = g["drag_end"] + quat_to_matrix(q_dig) @ CUP_CENTRE + SCOOP_UP
        step = SCOOP_STEP
    else:
        cup_goal = g["lift"] + quat_to_matrix(q_lift) @ CUP_CENTRE
        step = LIFT_STEP
    d = cup_goal - cup
    n = float(np.linalg.norm(d))
    cup_next = cup + (d * (step / n) if n > step else d)
    return step_towards(task, x, cup_next - quat_to_matrix(q_next) @ CUP_CENTRE, q_next, 1.0, MAX_POS_STEP,
                        MAX_ROT_STEP)
