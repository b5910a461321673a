"""Peg Insertion on ManiSkill3's PegInsertionSide-v1, with the peg/hole geometry as a parameter.

ManiSkill3 randomises the peg half-width in 15-25 mm with 3 mm of clearance; the paper uses a
25 x 25 mm peg face in a 34 x 34 mm hole (9 mm of play, i.e. 4.5 mm clearance per side). Our
registered env ``NodeilPegInsertionSide-v1`` (nodeil.envs.peg_insertion) takes ``peg_half_width`` /
``clearance`` (defaults: the paper's) and keeps everything else (randomised poses, success rule,
dense reward) from ManiSkill's task. ``peg_half_width=None`` reproduces ManiSkill's randomised width.

State x (31,), in this order: tcp_pose (pos 3 + wxyz quat 4, world frame), tcp_velocity (linear
3 m/s + angular 3 rad/s, world frame), gripper_opening (1, m), peg_pose (7), peg_head_pos (3), hole_pose (7).
Skills: reach, grasp, reach_target (carry the peg to the standoff in front of the hole), insert
(align on the hole's axis and push; entered once the head is near the axis from the standoff on,
``insert_ready``; left again for the carry once it is well off, ``insert_lost``).
Goal g: the grasp pose for reach/grasp; for the carry and the insert, where the TCP must go for the
head to reach the hole centre. The TCP velocity makes the state Markov: without it the expert's next
displacement (accelerating or braking) is not a function of x.

The state rules (``holding``, ``empty_grasp``, ``insert_ready``, ``insert_lost``) are functions of x
here, read by segmentation and rollouts through the task and imported by the state-feedback expert
(nodeil.experts.peg_feedback).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nodeil.tasks.base import StatePart, Task, env_numpy, register_task
from nodeil.tasks.geometry import quat_angle_deg, quat_conj, quat_rotate

PAPER_PEG_HALF_WIDTH = 0.0125  # 25 mm face
PAPER_CLEARANCE = 0.0045  # 34 mm hole

#: finger openings (m): below EMPTY the fingers met nothing; a held 25 mm peg reads ~ 0.025
EMPTY_OPENING = 0.006
HOLD_WIDTH_MARGIN = 0.004
HOLD_AXIS_DIST = 0.02  # TCP within this of the peg's axis line while holding
STANDOFF = 0.03  # head this far in front of the box face before pushing
INSERT_RADIUS = 0.04  # head within this of the hole axis from the standoff on: the insert skill
#: ... and once it is this far off again, the insert skill is left for the carry (the demos never
#: come back out past 40 mm once in; 20 mm of hysteresis keeps the tracker from chattering)
INSERT_EXIT_RADIUS = 0.06


def peg_geometry(task: Task, x: np.ndarray) -> dict[str, np.ndarray | float]:
    """Named quantities the rules, the expert (and the failure analysis) read from x."""
    tcp = x[task.part_slice("tcp_pose")]
    peg = x[task.part_slice("peg_pose")]
    head = x[task.part_slice("peg_head_pos")]
    hole = x[task.part_slice("hole_pose")]
    half_length = float(np.linalg.norm(head - peg[:3]))
    axis = (head - peg[:3]) / max(half_length, 1e-9)
    head_in_hole = quat_rotate(quat_conj(hole[3:7]), head - hole[:3])
    axis_in_hole = quat_rotate(quat_conj(hole[3:7]), axis)
    return {"tcp_p": tcp[:3], "tcp_q": tcp[3:7], "peg_p": peg[:3], "peg_q": peg[3:7], "head": head,
            "hole_p": hole[:3], "hole_q": hole[3:7], "half_length": half_length, "axis": axis,
            "head_in_hole": head_in_hole, "axis_in_hole": axis_in_hole,
            "opening": float(x[task.part_slice("gripper_opening")][0])}


def peg_width(task: Task) -> float:
    """The peg's face width (m): the task's geometry param; ManiSkill's randomised widths are <= 50 mm."""
    hw = getattr(task, "peg_half_width", None)
    return 2 * hw if hw is not None else 0.05


def holding(task: Task, x: np.ndarray) -> bool:
    """Fingers closed on the peg: closed to about the peg's width, not empty, TCP on the peg's axis line."""
    g = peg_geometry(task, x)
    if not EMPTY_OPENING < g["opening"] < peg_width(task) + HOLD_WIDTH_MARGIN:
        return False
    rel = np.asarray(g["tcp_p"]) - np.asarray(g["peg_p"])
    along = float(rel @ g["axis"])
    off_axis = float(np.linalg.norm(rel - along * g["axis"]))
    return off_axis < HOLD_AXIS_DIST and abs(along) < float(g["half_length"])


def empty_grasp(task: Task, x: np.ndarray) -> bool:
    return float(x[task.part_slice("gripper_opening")][0]) <= EMPTY_OPENING


def _standoff_distance(task: Task, x: np.ndarray) -> float:
    """How far (m) the peg's head is from the hole's axis at or past the standoff point."""
    g = peg_geometry(task, x)
    h = np.asarray(g["head_in_hole"])
    before_standoff = max(0.0, (-float(g["half_length"]) - STANDOFF) - float(h[0]))
    return float(np.hypot(before_standoff, np.linalg.norm(h[1:])))


def insert_ready(task: Task, x: np.ndarray) -> bool:
    """The peg's head is within INSERT_RADIUS of the hole's axis at or past the standoff point: the
    skill tracker's rule into the insert skill (align at the standoff, then push). Its own
    Control-NODE is fitted to these steps alone, at their scale, not as the tail of the carry."""
    return _standoff_distance(task, x) < INSERT_RADIUS


def insert_lost(task: Task, x: np.ndarray) -> bool:
    """The head has moved more than INSERT_EXIT_RADIUS away from the standoff region: the rule
    out of the insert skill, back to the carry. Seen on fresh seeds (not the test split): an insert
    policy entered 30-40 mm before the standoff drifted backwards for 0.4 m and never returned,
    since nothing but the carry has learnt to bring the peg to the hole."""
    return _standoff_distance(task, x) > INSERT_EXIT_RADIUS


@register_task
class PegInsertion(Task):
    name = "peg_insertion"
    env_id = "NodeilPegInsertionSide-v1"
    skills = ("reach", "grasp", "reach_target", "insert")
    #: the paper's g: the object's or target's pose
    paper_goal_parts = ("peg_pose", "peg_pose", "hole_pose", "hole_pose")
    entry_rules = {"insert": insert_ready}
    exit_rules = {"insert": insert_lost}
    segmentation_rule = "gripper"
    high_precision = True
    state_parts = (
        StatePart("tcp_pose", 7, "pose"),
        StatePart("tcp_velocity", 6, "twist"),
        StatePart("gripper_opening", 1, "scalar"),
        StatePart("peg_pose", 7, "pose"),
        StatePart("peg_head_pos", 3, "pos"),
        StatePart("hole_pose", 7, "pose"),
    )
    quat_refs = {
        "tcp_pose": np.array([0.0, 1.0, 0.0, 0.0]),  # gripper pointing down
        "peg_pose": np.array([np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)]),  # yaw pi/2, the mean of its range
        "hole_pose": np.array([np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)]),
    }
    workspace_low = np.array([-0.4, -0.6, 0.0])
    workspace_high = np.array([0.4, 0.6, 0.5])

    def __init__(self, peg_half_width: float | None = PAPER_PEG_HALF_WIDTH, clearance: float = PAPER_CLEARANCE):
        self.peg_half_width = peg_half_width
        self.clearance = clearance

    def env_kwargs(self) -> dict[str, Any]:
        return {"peg_half_width": self.peg_half_width, "clearance": self.clearance}

    def holding(self, x: np.ndarray) -> bool:
        return holding(self, x)  # the module's rule (a method body does not see the class's names)

    def empty_grasp(self, x: np.ndarray) -> bool:
        return empty_grasp(self, x)

    def state(self, env) -> np.ndarray:
        base = env.unwrapped
        tcp = env_numpy(base.agent.tcp.pose.raw_pose)
        vel = np.concatenate([env_numpy(base.agent.tcp.linear_velocity), env_numpy(base.agent.tcp.angular_velocity)])
        peg = env_numpy(base.peg.pose.raw_pose)
        head = env_numpy(base.peg_head_pose.p)  # (ManiSkill's peg_head_pos adds the offset unrotated)
        hole = env_numpy(base.box_hole_pose.raw_pose)
        qpos = env_numpy(base.agent.robot.get_qpos())
        opening = np.array([qpos[-2] + qpos[-1]])
        return np.concatenate([
            tcp[:3], self._aligned("tcp_pose", tcp[3:]), vel, opening,
            peg[:3], self._aligned("peg_pose", peg[3:]), head,
            hole[:3], self._aligned("hole_pose", hole[3:]),
        ]).astype(np.float64)

    def goal(self, x: Any, skill: int) -> Any:
        """reach / grasp: the peg's pose. reach_target and insert: where the TCP must go for the peg's head to
        sit at the hole centre with today's grasp (hole + TCP - head; relative to the TCP that is the
        head-to-hole vector, which carries the peg's length and any in-hand slip), and the hole's
        orientation."""
        if skill < 2:
            return self.grasp_goal(x)
        hole = x[..., self.part_slice("hole_pose")]
        tcp = x[..., self.part_slice("tcp_pose")][..., :3]
        head = x[..., self.part_slice("peg_head_pos")]
        return self._cat([hole[..., :3] + tcp - head, hole[..., 3:7]])

    def grasp_goal(self, x: Any) -> Any:
        """(..., 7) the grasp pose the expert closes at, in arithmetic that works on numpy and torch:
        the point L/2 + 10 mm behind the peg's centre along its axis (L = half-length, from the head
        position), and the peg's orientation turned by pi about its axis (TCP pointing down, TCP x
        along the peg). It equals the state-feedback expert's grasp_pose (nodeil.experts.peg_feedback) for a
        peg lying flat."""
        peg = x[..., self.part_slice("peg_pose")]
        c, q = peg[..., :3], peg[..., 3:7]
        d = x[..., self.part_slice("peg_head_pos")] - c
        half_length = (d[..., 0:1] ** 2 + d[..., 1:2] ** 2 + d[..., 2:3] ** 2) ** 0.5
        p = c - d * (0.5 + 0.01 / half_length)
        # q * (0, 1, 0, 0): rotation by pi about the peg's own x axis
        w, qx, qy, qz = q[..., 0:1], q[..., 1:2], q[..., 2:3], q[..., 3:4]
        q_tcp = self._cat([-qx, w, qz, -qy])
        return self._cat([p, q_tcp])

    def metrics(self, env, info: dict | None = None) -> dict[str, float]:
        """success as ManiSkill implements it (head within 15 mm past the hole centre, inside the
        hole's cross-section); translation error = distance (m) of the peg head from that success
        region's axis segment (lateral offset, plus any shortfall in depth); rotation error = the
        axis-angle (deg) between the peg and the goal pose."""
        base = env.unwrapped
        # ManiSkill's evaluate() is has_peg_inserted()
        success, head_at_hole = base.has_peg_inserted() if info is None else (info["success"],
                                                                              info["peg_head_pos_at_hole"])
        h = env_numpy(head_at_hole)
        shortfall = max(0.0, -0.015 - float(h[0]))
        trans = float(np.sqrt(shortfall**2 + h[1] ** 2 + h[2] ** 2))
        rot = float(quat_angle_deg(env_numpy(base.peg.pose.q), env_numpy(base.goal_pose.q)))
        return {"success": float(bool(env_numpy(success))), "translation_error_m": trans, "rotation_error_deg": rot}
