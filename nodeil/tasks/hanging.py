"""Hanging: carry a towel strip held at its middle over a horizontal rod and let go (paper Sec. IV-A).

ManiSkill3 has no cloth, so the towel is a strip of ``N_LINKS`` capsules, each one lying across
the strip (parallel to the rod), joined by revolute joints about that same axis: a towel strip
bends easily about its width and hardly at all in its own plane, so one bending axis per joint is
the physical model, not a simplification of it. Each joint has a weak spring (``BEND_STIFFNESS``)
towards straight plus damping, and the links feel air drag (link damping): held at its middle the
strip droops into a tent (an inverted V) that the rod can enter from below, and lying on the rod
it drapes the same way. The strip is one
free-floating articulation (reduced coordinates: stable at 5 substeps per control step) whose root
is the middle link, fixed below the TCP by a locked drive (``nodeil.envs.tools.attach_rigidly``).

Release is the action's gripper flag: the first control step whose command opens the gripper
(psi > 0) unlocks the drive before the physics substeps, inside ``step`` (so a policy's command
releases the towel in closed-loop evaluation exactly as the expert's did in the demos). It cannot
be undone within an episode. Closing the fingers (psi < 0) is what holds the towel visually.

A rod (capsule) on two posts stands on the table. Randomised from the episode seed: the rod's
centre (x, y), height and yaw (its axis is the world y axis rotated by up to ``ROD_YAW_RANGE``),
and the robot's initial joint configuration (so the TCP start pose and yaw vary by a few cm/deg).

Success (only once settled; closed-loop evaluation stops at the first success): released for at
least ``SETTLE_STEPS`` control steps, every link's mean speed below ``REST_SPEED`` over each of
the last ``REST_STEPS`` control steps, both end links more than ``ENDS_BELOW`` below the rod
axis, no link near the table, and some link resting on the rod (within ``ON_ROD_DIST`` of its
axis, between the posts).

State x (27,), in this order: tcp_pose (pos 3 + wxyz quat 4, world), tcp_velocity (linear 3 +
angular 3, world), rod_pose (7: centre of the rod axis; yaw only), carry_point (3: the TCP
position above the rod where carrying ends; the strip's ends clear the rod there), release_point
(3: the TCP position at which the towel's middle sits just above the rod), released (1: 0 / 1).
The released flag keeps x Markov: after release the TCP moves the same way but the towel no
longer follows. Goals ("distance" rule): carry -> carry_point, release -> release_point.

The env (``NodeilHanging-v1``, with the strip's measured rest shape ``REST_BEND``) is in
nodeil.envs.hanging; the constants and the waypoints, which the env, this adapter and the experts
share, are here.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nodeil.tasks.base import StatePart, Task, env_numpy, register_task
from nodeil.tasks.geometry import quat_mul

# ---- towel strip (m, kg) -------------------------------------------------------------------------
N_LINKS = 31  # odd: the middle link is the articulation root, held by the hand
LINK_PITCH = 0.011  # distance between neighbouring link axes (strip length 0.33 m)
LINK_RADIUS = 0.005
LINK_HALF_WIDTH = 0.04  # capsule half-length along the strip's width (towel width ~9 cm)
LINK_DENSITY = 250.0  # 1.7 g per link, 53 g towel
BEND_STIFFNESS = 4.0  # N m / rad per joint, towards straight
BEND_DAMPING = 0.1  # N m s / rad per joint
LINK_LINEAR_DAMPING = 4.0  # 1/s: a towel's air drag is large for its weight; it stops swinging in ~1 s
LINK_ANGULAR_DAMPING = 4.0
BEND_LIMIT = 1.4  # rad per joint: the strip cannot fold onto itself
HOLD_DROP = 0.022  # the middle link's axis sits this far below the TCP (just under the fingertips)
HAND_TO_TCP = 0.1034  # Panda: the TCP is this far along the hand link's z axis
TOWEL_FRICTION = 1.0
NO_HAND_COLLISION_BIT = 5  # collision group 2 bit shared by the towel and the hand (ManiSkill uses 29-31)

# ---- rod on two posts ---------------------------------------------------------------------------
ROD_RADIUS = 0.012
ROD_HALF_LENGTH = 0.17
POST_HALF = 0.012  # posts are square, 24 mm
POST_LENGTH = 0.45  # long enough to reach below the table top for every rod height
ROD_X_RANGE = (0.0, 0.1)
ROD_Y_RANGE = (-0.1, 0.1)
ROD_Z_RANGE = (0.20, 0.26)  # rod axis height above the table
ROD_YAW_RANGE = (-np.pi / 9, np.pi / 9)  # +-20 deg about the world y axis direction

# ---- robot start: a high "carrying" configuration, TCP pointing down above the table -------------
START_QPOS = np.array([0.0, -0.25, 0.0, -1.9, 0.0, 1.65, np.pi / 4, 0.0, 0.0])
START_QPOS_NOISE = 0.06  # rad, per arm joint

# ---- waypoints ----------------------------------------------------------------------------------
CARRY_CLEARANCE = 0.20  # carry_point: TCP this far above the rod axis (the drooping ends clear it)
RELEASE_GAP = 0.004  # release_point: gap between the middle link and the rod's top

# ---- success ------------------------------------------------------------------------------------
SETTLE_STEPS = 6  # control steps since release before success can be true
REST_SPEED = 0.05  # m/s: every link's mean speed over a control step below this = a slow step
REST_STEPS = 3  # consecutive slow steps = (nearly) at rest
ENDS_BELOW = 0.02  # both end links at least this far below the rod axis
GROUND_CLEARANCE = 0.02  # no link centre lower than this above the table top
ON_ROD_DIST = ROD_RADIUS + LINK_RADIUS + 0.005  # a link this close to the rod axis touches the rod

TCP_DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # wxyz: TCP z axis pointing down, x along world x


def yaw_quat(yaw: float) -> np.ndarray:
    """wxyz quaternion of a rotation by ``yaw`` (rad) about the world z axis."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def rod_axis(rod_yaw: float) -> np.ndarray:
    """Unit direction (3,) of the rod axis in the world: the y axis rotated by ``rod_yaw``."""
    return np.array([-np.sin(rod_yaw), np.cos(rod_yaw), 0.0])


def release_tcp_quat(rod_yaw: float) -> np.ndarray:
    """TCP orientation (wxyz) that lays the strip across the rod: pointing down, yawed with the rod."""
    return quat_mul(yaw_quat(rod_yaw), TCP_DOWN)


def waypoints(rod_p: np.ndarray) -> dict[str, np.ndarray]:
    """The expert's TCP positions (world) for a rod whose axis centre is ``rod_p``."""
    release = rod_p + np.array([0.0, 0.0, ROD_RADIUS + LINK_RADIUS + RELEASE_GAP + HOLD_DROP])
    return {"carry_point": rod_p + np.array([0.0, 0.0, CARRY_CLEARANCE]), "release_point": release}


@register_task
class Hanging(Task):
    name = "hanging"
    env_id = "NodeilHanging-v1"
    skills = ("carry", "release")
    #: the paper's g: the object's or target's pose
    paper_goal_parts = ("rod_pose", "rod_pose")
    segmentation_rule = "distance"
    high_precision = False
    planner_control_mode = "pd_ee_pose"
    state_parts = (
        StatePart("tcp_pose", 7, "pose"),
        StatePart("tcp_velocity", 6, "twist"),
        StatePart("rod_pose", 7, "pose"),
        StatePart("carry_point", 3, "pos"),
        StatePart("release_point", 3, "pos"),
        StatePart("released", 1, "scalar"),
    )
    quat_refs = {
        "tcp_pose": TCP_DOWN,
        "rod_pose": np.array([1.0, 0.0, 0.0, 0.0]),  # yaw 0, the middle of its range
        "action": TCP_DOWN,
    }
    # covers the start poses (TCP z up to ~0.6 with the qpos noise), the carry points above the
    # rod and the release points on it
    workspace_low = np.array([-0.35, -0.35, 0.1])
    workspace_high = np.array([0.25, 0.35, 0.7])

    def env_kwargs(self) -> dict[str, Any]:
        return {}

    def state(self, env) -> np.ndarray:
        base = env.unwrapped
        tcp = env_numpy(base.agent.tcp.pose.raw_pose)
        vel = np.concatenate([env_numpy(base.agent.tcp.linear_velocity), env_numpy(base.agent.tcp.angular_velocity)])
        wp = base.waypoints
        return np.concatenate([
            tcp[:3], self._aligned("tcp_pose", tcp[3:]), vel,
            base.rod_p, self._aligned("rod_pose", base.rod_q),
            wp["carry_point"], wp["release_point"], [float(base.released)],
        ]).astype(np.float64)

    def goal(self, x: Any, skill: int) -> Any:
        part = ("carry_point", "release_point")[min(skill, 1)]
        return x[..., self.part_slice(part)]

    def metrics(self, env, info: dict | None = None) -> dict[str, float]:
        """success: released, settled and hanging on the rod (the module docstring has the
        rule; ``HangingEnv.evaluate`` in nodeil.envs.hanging implements it). translation_error_m:
        horizontal distance (m) of the strip's middle link from the rod axis, i.e. how far
        off-centre the strip hangs (0 = its middle on top of the rod; a strip that slid or fell is
        far off). rotation_error_deg: angle (deg, 0..90) between the
        strip's width direction (the middle link's capsule axis) and the rod axis: how crooked it
        lies across the rod (the TCP yaw error at release, while it is still held). Extras:
        released (0/1), min_link_height_m (lowest link centre above the table)."""
        base = env.unwrapped
        info = base.evaluate() if info is None else info
        pts = base.link_positions()
        mid = base.rod_frame(pts[N_LINKS // 2])
        cos = abs(float(base.middle_axis() @ rod_axis(base.rod_yaw)))
        return {"success": float(bool(info["success"][0])), "translation_error_m": float(abs(mid[0])),
                "rotation_error_deg": float(np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))),
                "released": float(base.released), "min_link_height_m": float(pts[:, 2].min())}
