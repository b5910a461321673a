"""Kits Assembling: pick up an L-shaped piece and insert it into the matching pocket of a kit board.

ManiSkill3's ``AssemblingKits-v1`` downloads its meshes at run time, so this task's env
(``NodeilKitsAssembling-v1``, nodeil.envs.kits_assembling) builds everything from boxes. The piece
is an L (a 90 x 25 mm long arm plus a 25 x 35 mm short arm, 40 mm tall): it
has no rotational symmetry, so only one yaw fits. The board is a kinematic plate (10 mm) whose top
layer (10 mm) tiles the board's footprint *minus* the L-shaped pocket, which is ``clearance``
(default 4 mm) larger than the piece on every side. The piece frame sits at the centre of the long
arm at mid height; the slot frame is where that frame is when the piece rests on the pocket floor.

Randomised from the episode seed (torch RNG under ManiSkill's seeded ``fork_rng``): piece position
on the table in front of the robot and its yaw (+-45 deg about the nominal), board position and yaw
(+-20 deg), plus the robot's initial joint noise (TableSceneBuilder).

Success (``evaluate``): piece-slot X-Y distance < 20 mm, yaw difference < 10 deg, resting in the
pocket (frame height within 5 mm of the slot frame, tilt < 10 deg) and released (not grasped).

State x (28,), in this order: tcp_pose (pos 3 + wxyz quat 4, world frame), tcp_velocity (linear 3
m/s + angular 3 rad/s, world frame), gripper_opening (1, m), piece_pose (7), slot_pose (7).
Skills: reach, grasp, reach_target (carry the piece towards the pocket), place (the final
approach, alignment and lowering into the pocket; entered once the piece is within 50 mm of the
slot in X-Y, ``place_ready``), release (open and back off; entered once the piece rests in the
pocket, ``release_ready``).
Goal g: the piece pose for reach / grasp; for the later skills the TCP pose that puts the piece (as
it sits in the hand) onto the slot frame, slot * piece^-1 * tcp.

The state rules (``holding``, ``empty_grasp``, ``place_ready``, ``release_ready``) and the geometry
they read (``kits_geometry``, ``grasp_pose``) are functions of x here; the state-feedback expert,
nodeil.experts.kits_feedback, imports them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nodeil.tasks.base import StatePart, Task, env_numpy, register_task
from nodeil.tasks.geometry import quat_angle_deg, quat_conj, quat_from_matrix, quat_mul, quat_rotate, quat_to_mat

#: (centre x, centre y, half x, half y) of the L's two arms in the piece frame (m)
PIECE_RECTS = ((0.0, 0.0, 0.045, 0.0125), (-0.0325, 0.03, 0.0125, 0.0175))
PIECE_HALF_HEIGHT = 0.02
PLATE_THICKNESS = 0.01  # board plate under the pocket floor
POCKET_DEPTH = 0.01  # height of the board's top layer (the pocket walls)
BOARD_HALF = (0.075, 0.06)  # board footprint half extents (board frame)
SLOT_IN_BOARD = (0.0, -0.0175)  # slot frame origin in the board frame: centres the L on the board
DEFAULT_CLEARANCE = 0.004

# success thresholds (the brief's: 20 mm X-Y, 10 deg yaw), and what "resting in the slot" means
XY_TOL = 0.02
YAW_TOL_DEG = 10.0
HEIGHT_TOL = 0.005  # half the pocket depth: a piece lying on the walls is >= 10 mm too high
TILT_TOL_DEG = 10.0

# yaw 0 puts the piece's long-arm normal (its y axis) along the Panda's initial closing axis (world
# -y): the grasp then turns the wrist <= 45 deg and the placement <= 20 deg from its start, far from
# the last joint's limits, and the TCP quaternion stays well away from its sign reference's flip
NOMINAL_PIECE_YAW = 0.0
NOMINAL_BOARD_YAW = 0.0

# ---- the state rules (segmentation, rollouts and the expert read them) -------------------------
#: grasp this far below the piece's top face (as the planner expert): fingertips stay above the walls
GRASP_BELOW_TOP = 0.015
#: the long arm's width (m), across which the fingers close
PIECE_WIDTH = 2 * PIECE_RECTS[0][3]
#: finger openings (m): below EMPTY the fingers met nothing; a held 25 mm arm reads ~ 0.025
EMPTY_OPENING = 0.006
HOLD_WIDTH_MARGIN = 0.004
HOLD_DIST = 0.02  # TCP within this of the grasp point (piece frame) while holding
PLACE_RADIUS = 0.05  # piece within this X-Y distance of the slot: the place skill (place_ready)
RELEASE_HEIGHT = 0.004
RELEASE_XY_TOL = 0.006
RELEASE_YAW_TOL_DEG = 0.75 * YAW_TOL_DEG  # in the pocket the walls keep the yaw far below this


def kits_geometry(task: Task, x: np.ndarray) -> dict:
    """Named quantities the rules, the expert (and the failure analysis) read from x."""
    tcp = x[task.part_slice("tcp_pose")]
    piece = x[task.part_slice("piece_pose")]
    slot = x[task.part_slice("slot_pose")]
    # piece in the slot frame: X-Y distance, yaw, height (as KitsAssemblingEnv.placement_errors)
    rel_p = quat_rotate(quat_conj(slot[3:7]), piece[:3] - slot[:3])
    rel_m = quat_to_mat(quat_mul(quat_conj(slot[3:7]), piece[3:7]))
    return {"tcp_p": tcp[:3], "tcp_q": tcp[3:7], "piece_p": piece[:3], "piece_q": piece[3:7],
            "slot_p": slot[:3], "slot_q": slot[3:7],
            "xy_err": float(np.linalg.norm(piece[:2] - slot[:2])),
            "yaw_err_deg": float(np.degrees(np.arctan2(rel_m[1, 0], rel_m[0, 0]))),
            "height": float(piece[2] - slot[2]), "rel_p": rel_p,
            "opening": float(x[task.part_slice("gripper_opening")][0])}


def grasp_pose(g: dict) -> tuple[np.ndarray, np.ndarray]:
    """TCP grasp pose: pointing down at the long arm's centre, closing along the piece's y axis (the
    sign nearer the TCP's current closing axis, so the wrist turns <= 90 deg)."""
    rot = quat_to_mat(g["piece_q"])
    tcp_closing = quat_to_mat(g["tcp_q"])[:, 1]
    c = np.array([rot[0, 1], rot[1, 1], 0.0])
    c /= max(np.linalg.norm(c), 1e-9)
    if float(c @ tcp_closing) < 0:
        c = -c
    z = np.array([0.0, 0.0, -1.0])
    q = quat_from_matrix(np.stack([np.cross(c, z), c, z], axis=1))
    p = np.asarray(g["piece_p"], float) + rot @ np.array([PIECE_RECTS[0][0], PIECE_RECTS[0][1], 0.0])
    p[2] = g["piece_p"][2] + PIECE_HALF_HEIGHT - GRASP_BELOW_TOP
    return p, q


def holding(task: Task, x: np.ndarray) -> bool:
    """Fingers closed on the piece: closed to about the arm's width (not empty) and the TCP at the
    grasp point, read in the piece frame."""
    g = kits_geometry(task, x)
    if not EMPTY_OPENING < g["opening"] < PIECE_WIDTH + HOLD_WIDTH_MARGIN:
        return False
    gp, _ = grasp_pose(g)
    return float(np.linalg.norm(np.asarray(g["tcp_p"]) - gp)) < HOLD_DIST


def empty_grasp(task: Task, x: np.ndarray) -> bool:
    return float(x[task.part_slice("gripper_opening")][0]) <= EMPTY_OPENING


def place_ready(task: Task, x: np.ndarray) -> bool:
    """The piece is within PLACE_RADIUS of its slot in X-Y: the skill tracker's rule into the place
    skill (the final approach, alignment and lowering). Its own Control-NODE is fitted to these
    few steps alone, at their scale, instead of being the tail of a 60-step carry."""
    return kits_geometry(task, x)["xy_err"] < PLACE_RADIUS


def release_ready(task: Task, x: np.ndarray) -> bool:
    """The held piece rests in the pocket, within the success tolerances less a margin: let go.
    This is also the state rule by which the skill tracker enters the release skill."""
    return release_ready_at(kits_geometry(task, x))


def release_ready_at(g: dict) -> bool:
    """``release_ready`` on the geometry ``kits_geometry`` read (for a caller that has it at hand)."""
    return (g["height"] < RELEASE_HEIGHT and g["xy_err"] < RELEASE_XY_TOL
            and abs(g["yaw_err_deg"]) < RELEASE_YAW_TOL_DEG)


def _qconj(task: Task, q: Any) -> Any:
    return task._cat([q[..., 0:1], -q[..., 1:4]])


def _qmul(task: Task, a: Any, b: Any) -> Any:
    """Hamilton product of wxyz quaternions (..., 4), numpy or torch alike."""
    aw, ax, ay, az = (a[..., i:i + 1] for i in range(4))
    bw, bx, by, bz = (b[..., i:i + 1] for i in range(4))
    return task._cat([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                      aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def _qrot(task: Task, q: Any, v: Any) -> Any:
    """Rotate vectors v (..., 3) by unit wxyz quaternions q (..., 4), numpy or torch alike."""
    qv = task._cat([v[..., 0:1] * 0, v])
    return _qmul(task, _qmul(task, q, qv), _qconj(task, q))[..., 1:4]


def _yaw_ref(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


@register_task
class KitsAssembling(Task):
    name = "kits_assembling"
    env_id = "NodeilKitsAssembling-v1"
    skills = ("reach", "grasp", "reach_target", "place", "release")
    #: the paper's g: the object's or target's pose
    paper_goal_parts = ("piece_pose", "piece_pose", "slot_pose", "slot_pose", "slot_pose")
    has_release_skill = True
    entry_rules = {"place": place_ready, "release": release_ready}
    segmentation_rule = "gripper"
    high_precision = True
    planner_control_mode = "pd_joint_pos"
    state_parts = (
        StatePart("tcp_pose", 7, "pose"),
        StatePart("tcp_velocity", 6, "twist"),
        StatePart("gripper_opening", 1, "scalar"),
        StatePart("piece_pose", 7, "pose"),
        StatePart("slot_pose", 7, "pose"),
    )
    quat_refs = {
        "tcp_pose": np.array([0.0, 1.0, 0.0, 0.0]),  # gripper pointing down
        "piece_pose": _yaw_ref(NOMINAL_PIECE_YAW),  # the middle of each yaw range
        "slot_pose": _yaw_ref(NOMINAL_BOARD_YAW),
    }
    # covers the piece spawn area, the board and the lift above both with a margin: over 100 expert
    # demos the TCP stayed in x [-0.10, 0.07], y [-0.23, 0.20], z [0.02, 0.22]
    workspace_low = np.array([-0.25, -0.35, 0.0])
    workspace_high = np.array([0.25, 0.35, 0.35])

    def __init__(self, clearance: float = DEFAULT_CLEARANCE):
        self.clearance = clearance

    def env_kwargs(self) -> dict[str, Any]:
        return {"clearance": self.clearance}

    def holding(self, x: np.ndarray) -> bool:
        return holding(self, x)  # the module's rule (a method body does not see the class's names)

    def empty_grasp(self, x: np.ndarray) -> bool:
        return empty_grasp(self, x)

    def state(self, env) -> np.ndarray:
        base = env.unwrapped
        tcp = env_numpy(base.agent.tcp.pose.raw_pose)
        vel = np.concatenate([env_numpy(base.agent.tcp.linear_velocity), env_numpy(base.agent.tcp.angular_velocity)])
        piece = env_numpy(base.piece.pose.raw_pose)
        slot = env_numpy(base.slot_pose.raw_pose)
        qpos = env_numpy(base.agent.robot.get_qpos())
        opening = np.array([qpos[-2] + qpos[-1]])
        return np.concatenate([
            tcp[:3], self._aligned("tcp_pose", tcp[3:]), vel, opening,
            piece[:3], self._aligned("piece_pose", piece[3:]),
            slot[:3], self._aligned("slot_pose", slot[3:]),
        ]).astype(np.float64)

    def goal(self, x: Any, skill: int) -> Any:
        """reach / grasp: the piece's pose. reach_target: where the TCP must go for the piece frame to
        sit on the slot frame with today's grasp: slot * piece^-1 * tcp (position slot + R_slot
        R_piece^T (tcp - piece), which carries the grasp offset and any in-hand slip; orientation
        q_slot q_piece^-1 q_tcp, sign-aligned as the TCP's). Numpy and torch alike."""
        if skill < 2:
            return x[..., self.part_slice("piece_pose")]
        return self.place_tcp_pose(x)

    def place_tcp_pose(self, x: Any) -> Any:
        """(..., 7): the TCP pose that puts the piece, as it sits in the hand in x, onto the slot frame."""
        tcp = x[..., self.part_slice("tcp_pose")]
        piece = x[..., self.part_slice("piece_pose")]
        slot = x[..., self.part_slice("slot_pose")]
        rel = _qmul(self, slot[..., 3:7], _qconj(self, piece[..., 3:7]))  # q_slot q_piece^-1
        p = slot[..., :3] + _qrot(self, rel, tcp[..., :3] - piece[..., :3])
        q = _qmul(self, rel, tcp[..., 3:7])
        ref = self.quat_refs["tcp_pose"]
        dot = sum(q[..., i:i + 1] * float(ref[i]) for i in range(4))
        q = q * (1 - 2 * (dot < 0))
        return self._cat([p, q])

    def metrics(self, env, info: dict | None = None) -> dict[str, float]:
        """success as ``KitsAssemblingEnv.evaluate`` (nodeil.envs.kits_assembling: X-Y < 20 mm, yaw <
        10 deg, resting in the pocket, released); translation error = X-Y distance (m) between the
        piece and slot frames; rotation error = the full geodesic angle (deg) between the piece and
        slot orientations (yaw plus any tilt). Extra: yaw_error_deg, height_error_m (piece frame
        above the slot frame)."""
        base = env.unwrapped
        info = base.evaluate() if info is None else info
        rot = float(quat_angle_deg(env_numpy(base.piece.pose.q), env_numpy(base.slot_pose.q)))
        return {"success": float(bool(env_numpy(info["success"]))),
                "translation_error_m": float(env_numpy(info["xy_error"])),
                "rotation_error_deg": rot, "yaw_error_deg": float(np.degrees(env_numpy(info["yaw_error"]))),
                "height_error_m": float(env_numpy(info["height_error"]))}
