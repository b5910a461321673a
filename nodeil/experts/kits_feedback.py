"""State-feedback expert for Kits Assembling: every action is a function of the state vector x alone.

Phases come from the state (nodeil.experts.feedback explains why), each a target pose the TCP
steps towards by at most MAX_POS_STEP / MAX_ROT_STEP per control step; ``tcp_velocity`` is never
read (the learned policy does not see it):

* placed (piece resting aligned in the pocket) and not holding: open, back off upwards;
* fingers closed on nothing (opening ~ 0): open and go back to hovering above the grasp point;
* not holding the piece: hover above the grasp point (the long arm's centre, fingers across the
  arm, i.e. along the piece's y axis, of its two signs the one nearer the TCP's closing axis),
  descend once aligned over it (fingers open), close once at it;
* holding, piece still on the table and the fingers not yet settled on it: keep closing in place;
* holding: carry the piece so that its frame sits PLACE_HOVER above the slot frame at the slot's
  orientation, slowing down on the way in (step ~ remaining distance; lift straight up first
  while it is low and far from the slot); the grasp transform is read from the state every step,
  so in-hand slip is corrected for, not assumed away;
* above the slot: lower down a funnel (the height allowed above the slot grows with the X-Y and
  yaw errors) onto the pocket floor at most LOWER_MAX_STEP per step, still steering the X-Y / yaw
  error to zero; a piece low but
  not fitting the pocket (a corner on the rim) is lifted back into the funnel, not pressed down;
* resting in the pocket within the tolerances (``release_ready``): release (open, hold still);
  then, not holding and placed: back off upwards. ``release_ready`` is also the skill tracker's
  rule into the release skill (nodeil.data.segment).

The gripper closes once, at the grasp point, and stays closed until the release: the reach /
grasp / reach_target / place / release segmentation of the "gripper" rule (nodeil.data.segment)
holds; place and release are entered by the state rules ``place_ready`` and ``release_ready``.
Those rules, the grasp checks and the geometry they read (``kits_geometry``, ``grasp_pose``) are
the task's (nodeil.tasks.kits_assembling); this module imports them.
"""

from __future__ import annotations

import numpy as np

from nodeil.experts.steps import step_towards
from nodeil.tasks.base import Task
from nodeil.tasks.geometry import quat_angle_deg, quat_conj, quat_mul, quat_rotate
from nodeil.tasks.kits_assembling import (
    DEFAULT_CLEARANCE,
    HEIGHT_TOL,
    PIECE_HALF_HEIGHT,
    PIECE_WIDTH,
    RELEASE_HEIGHT,
    RELEASE_XY_TOL,
    XY_TOL,
    YAW_TOL_DEG,
    KitsAssembling,
    empty_grasp,
    grasp_pose,
    holding,
    kits_geometry,
    release_ready_at,
)

#: the task whose expert this is (nodeil.experts.feedback finds it by this)
TASK = KitsAssembling

MAX_POS_STEP = 0.015  # m per control step
MAX_ROT_STEP = 0.12  # rad per control step
#: carry: step = CARRY_GAIN x the remaining distance to the hover pose, within [CARRY_MIN_STEP, MAX_POS_STEP]
CARRY_GAIN = 0.25
CARRY_MIN_STEP = 0.004
HOVER_HEIGHT = 0.06  # pre-grasp height above the grasp point
DESCEND_XY_TOL = 0.006
DESCEND_ROT_TOL_DEG = 5.0
CLOSE_POS_TOL = 0.005
DESCEND_MIN_OPENING = PIECE_WIDTH + 0.015  # descend over the arm only with the fingers well apart
SETTLED_WIDTH_MARGIN = 0.001  # closed this tight: the fingers are on the piece, lift it
ON_TABLE_Z = PIECE_HALF_HEIGHT + 0.004  # piece frame below this: still (about) on the table
PLACE_HOVER = 0.04  # piece frame this high above the slot frame before lowering
LOWER_MAX_STEP = 0.008  # m per step while lowering: time for the X-Y / yaw correction before the walls
LIFT_Z = 0.03  # piece frame below slot frame + this and far from the slot in X-Y: lift straight up first
LIFT_XY = 0.03
#: descent funnel above the slot: full descent below half these errors, hover at 1.5x
FUNNEL_XY = 0.006
FUNNEL_YAW_DEG = 4.0
IN_POCKET_HEIGHT = 0.012  # piece frame this close above the slot frame: the piece is down between the walls
PLACE_DEPTH = -0.001  # lower the piece frame to this height above the slot frame (the floor stops it)
#: lever arm (m) of the yaw error in ``misfit``: the long arm's half length plus a margin
FIT_ARM = 0.05
FIT_LOWER = 0.75  # lower the last IN_POCKET_HEIGHT only when misfit is below this
RETREAT = 0.05


def place_tcp_pose(g: dict, height: float) -> tuple[np.ndarray, np.ndarray]:
    """TCP pose that puts the piece, as it sits in the hand now, ``height`` above the slot frame at
    the slot's orientation: slot * piece^-1 * tcp."""
    piece_q = np.asarray(g["piece_q"])
    rel_p = quat_rotate(quat_conj(piece_q), np.asarray(g["tcp_p"]) - np.asarray(g["piece_p"]))
    rel_q = quat_mul(quat_conj(piece_q), g["tcp_q"])
    slot_q = np.asarray(g["slot_q"])
    p = np.asarray(g["slot_p"]) + np.array([0.0, 0.0, height]) + quat_rotate(slot_q, rel_p)
    return p, quat_mul(slot_q, rel_q)


def misfit(g: dict) -> float:
    """How far the piece is from fitting the pocket: (X-Y error + the yaw error's sweep at the arm's
    end) / the wall clearance; >= 1: a corner is over a wall."""
    return (g["xy_err"] + FIT_ARM * abs(np.radians(g["yaw_err_deg"]))) / DEFAULT_CLEARANCE


def in_pocket(g: dict) -> bool:
    """The piece is down between the pocket walls, or low above the pocket and fitting it: lower it
    to the floor. Low but not fitting (a corner on the rim): not in the pocket, the funnel lifts it
    to where it may realign instead of pressing it onto the rim."""
    if g["xy_err"] >= RELEASE_XY_TOL:  # beside the pocket (e.g. still on the table): not in it
        return False
    return g["height"] < HEIGHT_TOL or (g["height"] < IN_POCKET_HEIGHT and misfit(g) < FIT_LOWER)


def placed(g: dict) -> bool:
    """The piece rests in the pocket within the success tolerances (less a margin)."""
    return (g["xy_err"] < XY_TOL * 0.75 and abs(g["yaw_err_deg"]) < YAW_TOL_DEG * 0.75
            and abs(g["height"]) < RELEASE_HEIGHT)


def phase(task: Task, x: np.ndarray) -> str:
    """The expert's phase at x (for traces and tests); expert_action branches the same way."""
    return _decide(task, x)[0]


def expert_action(task: Task, x: np.ndarray) -> np.ndarray:
    return _decide(task, x)[1]


def _decide(task: Task, x: np.ndarray) -> tuple[str, np.ndarray]:
    g = kits_geometry(task, x)
    tcp_p, tcp_q = np.asarray(g["tcp_p"]), np.asarray(g["tcp_q"])

    def go(p, q, grip, max_step=MAX_POS_STEP):
        return step_towards(task, x, p, q, grip, max_step, MAX_ROT_STEP)

    is_holding = holding(task, x)
    if not is_holding and placed(g) and not empty_grasp(task, x):
        return "retreat", go(tcp_p + [0, 0, RETREAT], tcp_q, +1.0)
    if empty_grasp(task, x):
        gp, gq = grasp_pose(g)
        return "reopen", go(gp + [0, 0, HOVER_HEIGHT], gq, +1.0)
    if not is_holding:
        gp, gq = grasp_pose(g)
        xy_err = float(np.linalg.norm((gp - tcp_p)[:2]))
        rot_err = float(quat_angle_deg(gq, tcp_q))
        if float(np.linalg.norm(gp - tcp_p)) < CLOSE_POS_TOL and rot_err < DESCEND_ROT_TOL_DEG:
            return "close", go(gp, gq, -1.0)
        if xy_err < DESCEND_XY_TOL and rot_err < DESCEND_ROT_TOL_DEG and g["opening"] > DESCEND_MIN_OPENING:
            return "descend", go(gp, gq, +1.0)
        return "hover", go(gp + [0, 0, HOVER_HEIGHT], gq, +1.0)
    # holding
    if g["piece_p"][2] < ON_TABLE_Z and g["opening"] > PIECE_WIDTH + SETTLED_WIDTH_MARGIN:
        gp, gq = grasp_pose(g)
        return "close", go(gp, gq, -1.0)
    if release_ready_at(g):  # the geometry is already at hand: not release_ready(task, x)
        return "release", go(tcp_p, tcp_q, +1.0)
    if in_pocket(g):
        p, q = place_tcp_pose(g, PLACE_DEPTH)
        return "lower", go(p, q, -1.0, LOWER_MAX_STEP)
    # above the slot: a funnel, the height allowed above the slot grows with the X-Y and yaw errors
    # (a smooth function of the state; an imitator blurs a hard "aligned" threshold into hovering)
    misalign = max(g["xy_err"] / FUNNEL_XY, abs(g["yaw_err_deg"]) / FUNNEL_YAW_DEG)
    allowed = float(np.clip(PLACE_HOVER * (misalign - 0.5), PLACE_DEPTH, PLACE_HOVER))
    if allowed < PLACE_HOVER and g["height"] < PLACE_HOVER + 0.01:
        p, q = place_tcp_pose(g, allowed)
        return "lower", go(p, q, -1.0, LOWER_MAX_STEP)
    p, q = place_tcp_pose(g, PLACE_HOVER)
    if g["height"] < LIFT_Z and g["xy_err"] > LIFT_XY:
        return "lift", go(np.array([tcp_p[0], tcp_p[1], max(p[2], tcp_p[2])]), q, -1.0)
    # slow down on the way in (step ~ remaining distance): a policy that arrives at full speed
    # overshoots the slot and lowers the piece onto the board beside the pocket (measured)
    step = float(np.clip(CARRY_GAIN * np.linalg.norm(p - tcp_p), CARRY_MIN_STEP, MAX_POS_STEP))
    return "carry", go(p, q, -1.0, step)
