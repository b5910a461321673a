"""State-feedback expert for Peg Insertion: every action is a function of the state vector x alone.

Phases come from the state (nodeil.experts.feedback explains why), each a target pose the TCP
steps towards by at most MAX_POS_STEP / MAX_ROT_STEP per control step:

* not holding the peg: hover above the grasp point (behind the peg's centre, fingers across
  its axis, TCP x along the peg's axis), descend once aligned over it, close once at it;
* fingers closed on nothing (opening ~ 0): open and go back to hovering;
* holding: carry the peg so that its head sits at the standoff point in front of the hole, on
  the hole's axis, at the hole's orientation; the grasp transform is read from the state every
  step, so in-hand slip is corrected for, not assumed away;
* on the axis and aligned (or already inside the box): push the head 10 mm further along the
  axis per step, still steering the lateral error to zero.

Skills (nodeil.data.segment's gripper rule): reach, grasp, reach_target (the carry), insert
(entered by the state rule ``insert_ready``: the head near the hole's axis from the standoff on).
The state rules and the geometry they read (``peg_geometry``, ``holding``, ``empty_grasp``, the
insert rules, ``STANDOFF``) are the task's (nodeil.tasks.peg_insertion); this module imports them.
"""

from __future__ import annotations

import numpy as np

from nodeil.experts.steps import step_towards
from nodeil.tasks.base import Task
from nodeil.tasks.geometry import quat_angle_deg, quat_conj, quat_from_matrix, quat_mul, quat_rotate
from nodeil.tasks.peg_insertion import STANDOFF, PegInsertion, empty_grasp, holding, peg_geometry

#: the task whose expert this is (nodeil.experts.feedback finds it by this)
TASK = PegInsertion

MAX_POS_STEP = 0.015  # m per control step (below evaluate.max_tcp_step: the clamp costs the expert nothing)
MAX_ROT_STEP = 0.12  # rad per control step
HOVER_HEIGHT = 0.06  # pre-grasp height above the grasp point
#: descent funnel: at half these errors the TCP may descend all the way, at 1.5x it hovers
DESCEND_XY_TOL = 0.01
DESCEND_ROT_TOL_DEG = 8.0
#: close once this near the grasp point (the fingers open 80 mm around a 25 mm peg)
CLOSE_XY_TOL = 0.008
CLOSE_Z_TOL = 0.006
#: the advance towards the face ramps down from full speed (aligned) to none at this lateral error
ALIGN_LATERAL_TOL = 0.004
ALIGN_ROT_TOL_DEG = 6.0
#: head this close to the hole axis counts as in the hole (hole half-width 17 mm, peg 12.5 mm)
INSIDE_LATERAL_TOL = 0.004
PUSH_STEP = 0.01
PUSH_DEPTH = 0.01  # final head depth past the hole centre


def grasp_pose(g: dict) -> tuple[np.ndarray, np.ndarray]:
    """TCP pose of the grasp: pointing down, x along the peg's (horizontal) axis, behind its centre."""
    a = np.array([g["axis"][0], g["axis"][1], 0.0])
    a /= max(np.linalg.norm(a), 1e-9)
    z = np.array([0.0, 0.0, -1.0])
    y = np.cross(z, a)
    q = quat_from_matrix(np.stack([a, y, z], axis=1))
    back = max(0.05, float(g["half_length"]) / 2 + 0.01)
    p = np.asarray(g["peg_p"]) - a * back
    p[2] = max(float(g["peg_p"][2]), 0.012)
    return p, q


def expert_action(task: Task, x: np.ndarray) -> np.ndarray:
    g = peg_geometry(task, x)
    tcp_p, tcp_q = np.asarray(g["tcp_p"]), np.asarray(g["tcp_q"])
    if empty_grasp(task, x):
        gp, gq = grasp_pose(g)
        return step_towards(task, x, gp + [0, 0, HOVER_HEIGHT], gq, +1.0, MAX_POS_STEP, MAX_ROT_STEP)
    if not holding(task, x):
        gp, gq = grasp_pose(g)
        xy_err = float(np.linalg.norm((gp - tcp_p)[:2]))
        rot_err = float(quat_angle_deg(gq, tcp_q))
        at_grasp = (xy_err < CLOSE_XY_TOL and abs(float(tcp_p[2] - gp[2])) < CLOSE_Z_TOL
                    and rot_err < DESCEND_ROT_TOL_DEG)
        if at_grasp:
            return step_towards(task, x, gp, gq, -1.0, MAX_POS_STEP, MAX_ROT_STEP)
        # a funnel: the height allowed above the grasp point grows with the horizontal (and
        # rotational) error, so the descent is a smooth function of the state, not a threshold
        misalign = max(xy_err / DESCEND_XY_TOL, rot_err / DESCEND_ROT_TOL_DEG)
        height = min(HOVER_HEIGHT, HOVER_HEIGHT * max(0.0, misalign - 0.5))
        return step_towards(task, x, gp + [0, 0, height], gq, +1.0, MAX_POS_STEP, MAX_ROT_STEP)
    # holding: steer the peg's head along the hole's axis
    L = float(g["half_length"])
    h = np.asarray(g["head_in_hole"])
    lateral = float(np.linalg.norm(h[1:]))
    tilt = float(np.degrees(np.arccos(np.clip(np.asarray(g["axis_in_hole"])[0], -1.0, 1.0))))
    face = -L  # the box spans +-L along the hole axis around the hole centre
    standoff_x = face - STANDOFF
    # in the hole: past the face with the head inside the hole's cross-section. A head at the face
    # plane but off the hole is jammed against the box: back off to the standoff and re-align.
    # (deep in the box the hole's walls bound the lateral error: past the face the head is in)
    inside = h[0] > face + 0.005 or (h[0] > face - 0.003 and lateral < INSIDE_LATERAL_TOL)
    jammed = h[0] > face - 0.003 and not inside
    if inside:
        target_x = min(h[0] + PUSH_STEP, PUSH_DEPTH)
    elif not jammed and h[0] > standoff_x - 0.01 and tilt < ALIGN_ROT_TOL_DEG:
        # near the standoff: advance in proportion to how well the head is aligned, laterally and
        # in tilt (a smooth gate, not a threshold: an imitator reproduces a ramp, a step it blurs
        # into hovering; a tilt threshold left learned policies parked at the standoff, 3-5 deg
        # off); both errors are steered to zero meanwhile
        gate = float(np.clip(1.0 - max(lateral / ALIGN_LATERAL_TOL, tilt / ALIGN_ROT_TOL_DEG), 0.0, 1.0))
        target_x = h[0] + PUSH_STEP * gate
    else:
        target_x = standoff_x
    # desired peg pose: the hole's orientation, head at (target_x, 0, 0) in the hole frame
    hole_p, hole_q = np.asarray(g["hole_p"]), np.asarray(g["hole_q"])
    peg_p_des = hole_p + quat_rotate(hole_q, np.array([target_x - L, 0.0, 0.0]))
    # keep today's grasp transform (peg -> TCP), read from the state
    peg_q = np.asarray(g["peg_q"])
    rel_p = quat_rotate(quat_conj(peg_q), tcp_p - np.asarray(g["peg_p"]))
    rel_q = quat_mul(quat_conj(peg_q), tcp_q)
    tcp_p_des = peg_p_des + quat_rotate(hole_q, rel_p)
    tcp_q_des = quat_mul(hole_q, rel_q)
    return step_towards(task, x, tcp_p_des, tcp_q_des, -1.0, MAX_POS_STEP, MAX_ROT_STEP)
