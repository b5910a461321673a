"""Beaker Filling: pour granular material (small rigid spheres) from a hand-held cup into a beaker.

A CPU stand-in for the paper's clay-filling task. The Panda carries an open cup built from five
thin boxes, fixed beyond its fingertips by a locked drive (nodeil.envs.tools.attach_rigidly; no
grasping, the gripper flag stays closed) and mounted pre-tilted by 45 deg (see CUP_PRETILT_DEG),
holding ``n_particles`` spheres of 5 mm radius (angular damping stands in for clay's resistance
to rolling). The beaker's visual is
ManiSkill's ``deformable_manipulation/beaker.glb`` (a unit-radius, 1.99-tall mesh, scaled by
``BEAKER_SCALE``); the mesh is concave, so its collision geometry is a base box plus a ring of
thin wall boxes matching the mesh's inner radius 0.876 and outer radius 1.0.

Randomised from the seed: the start TCP position (orientation fixed: gripper down) and the
beaker's position on the table. The pour tilts the cup about the world x axis around its -y lip,
so the particles leave over that lip; the pre-pour point puts the lip above the beaker axis.

Success (``evaluate``): at least ``success_fraction`` (0.9, the paper's threshold) of the
particles inside the beaker (centre within the inner radius, between the floor and the rim) and
all particles at rest (speed < ``REST_SPEED``).

State x (36,), in this order (world frame, quaternions wxyz sign-aligned to ``quat_refs``):
tcp_pose (7), tcp_velocity (linear 3 + angular 3), beaker_pose (7), beaker_height (1, m, rim
above its base), fill_fraction (1, fraction of particles inside), prepour_pose (7: the TCP pose
that puts the upright cup's lip above the beaker axis, the "carry" target), pour_pose (7: the
TCP pose at the end of the pour, the "pour" target). The last two are functions of the beaker
pose only; they are parts of x so that ``goal`` is pure slicing.

The env (``NodeilBeakerFilling-v1``) and the SAPIEN-pose geometry of the mount and the pour
(``CUP_IN_TCP``, ``prepour_and_pour_tcp``, ``tilt_about_lip``) are in nodeil.envs.beaker_filling.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nodeil.tasks.base import StatePart, Task, env_numpy, register_task
from nodeil.tasks.geometry import normalize_quat, quat_mul

#: the glb's dimensions (nodeil.envs.beaker_filling.BEAKER_GLB, read with trimesh): outer radius
#: 1.0, inner 0.876, inner floor at 0.1, height 1.989; scaled to a 6 cm radius, 11.9 cm tall beaker
BEAKER_SCALE = 0.06
BEAKER_R_OUT = 1.0 * BEAKER_SCALE
BEAKER_R_IN = 0.876 * BEAKER_SCALE
BEAKER_FLOOR = 0.1 * BEAKER_SCALE
BEAKER_HEIGHT = 1.989 * BEAKER_SCALE
BEAKER_WALL_BOXES = 20

#: cup (the tool): inner width (x and y), inner depth, wall thickness; its frame has its origin at
#: the centre of the opening, z up. Its opening sits CUP_GAP out along the fingers' axis (at 25 mm
#: the tilted fingertips still touched its rim and pushed it 9 deg out of place).
CUP_W = 0.05
CUP_D = 0.03
CUP_T = 0.004
CUP_GAP = 0.04
#: the pour lip: top of the -y wall, in the cup frame
LIP_IN_CUP = np.array([0.0, -(CUP_W / 2 + CUP_T / 2), 0.0])
#: The cup is mounted tilted by CUP_PRETILT_DEG about the TCP's x axis: the hand then carries the
#: upright cup tilted by -45 deg and ends a 115 deg pour at +70 deg. Measured: from a gripper-down
#: mount the Panda's pd_ee_pose IK stalls at 75-110 deg of tilt over much of the table (joint 2
#: and 6 limits), while -45..+70 deg is tracked exactly over the whole beaker region.
CUP_PRETILT_DEG = 45.0
TCP_DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # wxyz, gripper pointing down


def _quat_about_x(angle: float) -> np.ndarray:
    return np.array([np.cos(angle / 2), np.sin(angle / 2), 0.0, 0.0])


def tcp_quat_at_tilt(cup_tilt: float) -> np.ndarray:
    """TCP orientation (wxyz) for a cup tilted by ``cup_tilt`` rad about world +x (0 = upright).

    The product of the tilt about x with TCP_DOWN, in numpy but bit for bit as it used to be
    computed with SAPIEN's float32 Pose product (exact here: TCP_DOWN's components are 0 and 1, so
    the product only permutes and negates the float32 tilt quaternion; tests/test_task_beaker.py
    checks it against SAPIEN)."""
    tilt = _quat_about_x(cup_tilt - np.radians(CUP_PRETILT_DEG)).astype(np.float32).astype(np.float64)
    return normalize_quat(quat_mul(tilt, TCP_DOWN))


#: TCP orientation while carrying the upright cup
TCP_CARRY = tcp_quat_at_tilt(0.0)

PARTICLE_RADIUS = 0.005
PARTICLE_ANGULAR_DAMPING = 20.0
REST_SPEED = 0.05  # m/s: every particle slower than this counts as "at rest"
POUR_ANGLE_DEG = 115.0  # tilt of the cup at the end of the pour (about world +x)
#: the lip's height above the rim at the pre-pour pose: the cup's bottom then clears the rim
PREPOUR_CLEARANCE = CUP_D + CUP_T + 0.015
#: the lip is placed this far from the beaker axis on the cup's side (+y): the spheres leave the
#: lip moving towards -y and landed 3-5 cm beyond it (their centroid 2 cm off axis with a 25 mm offset)
PREPOUR_LIP_OFFSET_Y = 0.035

# randomisation boxes (world frame, m)
START_LOW = np.array([-0.12, 0.06, 0.24])
START_HIGH = np.array([0.0, 0.18, 0.30])
BEAKER_LOW = np.array([-0.06, -0.16])
BEAKER_HIGH = np.array([0.08, -0.04])


def prepour_lip(beaker_xy: np.ndarray) -> np.ndarray:
    """Where the cup's lip sits while it pours (world frame) for a beaker at ``beaker_xy``: the pour
    turns the cup about this point, PREPOUR_LIP_OFFSET_Y from the beaker axis."""
    return np.array([beaker_xy[0], beaker_xy[1] + PREPOUR_LIP_OFFSET_Y, BEAKER_HEIGHT + PREPOUR_CLEARANCE])


@register_task
class BeakerFilling(Task):
    name = "beaker_filling"
    env_id = "NodeilBeakerFilling-v1"
    skills = ("carry", "pour")
    #: the paper's g: the object's or target's pose
    paper_goal_parts = ("beaker_pose", "beaker_pose")
    segmentation_rule = "distance"
    high_precision = True
    planner_control_mode = "pd_ee_pose"
    state_parts = (
        StatePart("tcp_pose", 7, "pose"),
        StatePart("tcp_velocity", 6, "twist"),
        StatePart("beaker_pose", 7, "pose"),
        StatePart("beaker_height", 1, "scalar"),
        StatePart("fill_fraction", 1, "scalar"),
        StatePart("prepour_pose", 7, "pose"),
        StatePart("pour_pose", 7, "pose"),
    )
    #: every TCP quaternion (state, targets, action) is aligned to the mid-pour orientation: the
    #: whole carry + pour (-45..+70 deg about x) then lies on one side of the sign flip
    quat_refs = {
        "tcp_pose": tcp_quat_at_tilt(np.radians(POUR_ANGLE_DEG / 2)),
        "beaker_pose": np.array([1.0, 0.0, 0.0, 0.0]),
        "prepour_pose": tcp_quat_at_tilt(np.radians(POUR_ANGLE_DEG / 2)),
        "pour_pose": tcp_quat_at_tilt(np.radians(POUR_ANGLE_DEG / 2)),
    }
    workspace_low = np.array([-0.25, -0.35, 0.05])
    workspace_high = np.array([0.25, 0.35, 0.45])

    def __init__(self, n_particles: int = 32, success_fraction: float = 0.9):
        self.n_particles = n_particles
        self.success_fraction = success_fraction

    def env_kwargs(self) -> dict[str, Any]:
        return {"n_particles": self.n_particles, "success_fraction": self.success_fraction}

    def state(self, env) -> np.ndarray:
        base = env.unwrapped
        tcp = env_numpy(base.agent.tcp.pose.raw_pose)
        vel = np.concatenate([env_numpy(base.agent.tcp.linear_velocity), env_numpy(base.agent.tcp.angular_velocity)])
        beaker = env_numpy(base.beaker.pose.raw_pose)
        pre, pour = base.targets()
        frac = float(base.inside_beaker().mean())
        return np.concatenate([
            tcp[:3], self._aligned("tcp_pose", tcp[3:]), vel,
            beaker[:3], self._aligned("beaker_pose", beaker[3:]), [BEAKER_HEIGHT], [frac],
            pre.p, self._aligned("prepour_pose", np.asarray(pre.q)),
            pour.p, self._aligned("pour_pose", np.asarray(pour.q)),
        ]).astype(np.float64)

    def goal(self, x: Any, skill: int) -> Any:
        return x[..., self.part_slice("prepour_pose" if skill == 0 else "pour_pose")]

    def metrics(self, env, info: dict | None = None) -> dict[str, float]:
        """success: >= 90 % of the particles inside the beaker, all at rest (``evaluate``);
        translation error: horizontal distance (m) of the particles' centroid from the beaker
        axis (small when they are in; the cup's offset when nothing was poured; large when they
        spilt); rotation error: how far (deg) the cup's tilt falls short of the pouring angle
        POUR_ANGLE_DEG (0 at or beyond it). Extra: fill_fraction, lip_offset_m (horizontal
        distance of the cup's lip from where the expert pours from)."""
        base = env.unwrapped
        info = base.evaluate() if info is None else info
        axis = np.asarray(base.beaker.pose.sp.p)
        trans = float(np.linalg.norm(base.particle_positions().mean(0)[:2] - axis[:2]))
        lip_target = prepour_lip(axis[:2])
        lip_offset = float(np.linalg.norm(base.lip_position()[:2] - lip_target[:2]))
        rot = max(0.0, POUR_ANGLE_DEG - base.cup_tilt_deg())
        return {"success": float(bool(info["success"][0])), "translation_error_m": trans,
                "rotation_error_deg": float(rot), "fill_fraction": float(info["fill_fraction"][0]),
                "lip_offset_m": lip_offset}
