"""Excavating: dig a scoop fixed to the Panda hand into a pool of rigid spheres (paper Sec. IV-A).

ManiSkill3 has no granular material, so the "soft material" is a bed of small rigid spheres in a
box-shaped pool built from primitives (floor + four walls, kinematic). The spheres start in a
stable lattice (square layer / hollow layer / square layer, with sub-millimetre gaps) so that a
reset needs no settling steps. A dustpan-like scoop (handle, bottom plate, back and side walls,
open front) is fixed to the hand with ``attach_rigidly`` (nodeil.envs.tools); its frame coincides
with the TCP frame (TCP z = gripper approach axis, pointing down at the rest pose).

Randomised from the episode seed: the pool's xy position (``POOL_X_RANGE``, ``POOL_ABS_Y_RANGE``),
the target depth (8 - 18 mm, ``TARGET_DEPTH_RANGE``; the bed is ~38 mm deep) and the robot's
initial joint configuration (ManiSkill's qpos noise, so the start TCP pose varies).

Success (the paper's definition, "the depth that the end-effector would dig"): at some step of the
episode the scoop's tip (the midpoint of its front bottom edge) was more than ``target_depth``
below the bed's surface while inside the pool's inner footprint. Success is latched for the
episode: closed-loop evaluation stops at the first success, so the lift is *not* part of success;
how many spheres end up lifted in the scoop is reported as the extra metric ``lifted_particles``.

State x (30,), in this order: tcp_pose (pos 3 + wxyz quat 4, world), tcp_velocity (linear 3 +
angular 3, world), pool_pose (7; position = floor centre on the table, identity orientation),
target_depth (1, m below the surface), then the expert's waypoints as TCP positions (world):
predig_point (scoop tip above the pool), dig_point (tip below the target depth), lift_point
(scoop lifted above the pool). Goals for the "distance" segmentation rule: approach ->
predig_point, dig -> dig_point, lift -> lift_point.

The env (``NodeilExcavating-v1``) is in nodeil.envs.excavating; the constants and the waypoints,
which the env, this adapter and the experts share, are here.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nodeil.tasks.base import StatePart, Task, env_numpy, register_task
from nodeil.tasks.geometry import quat_angle_deg, quat_mul

# ---- particles: a 3-layer lattice (n x n, (n-1) x (n-1) in the hollows, n x n) ----------------------
PARTICLE_RADIUS = 0.008
GRID_N = 7
_GAP = 0.0005  # gap between neighbouring spheres at reset, so nothing starts interpenetrating
_SPACING = 2 * PARTICLE_RADIUS + _GAP
# vertical distance between layers for a sphere resting in the hollow of four spheres (plus a gap)
_LAYER_DZ = float(np.sqrt((2 * PARTICLE_RADIUS) ** 2 - (_SPACING / np.sqrt(2)) ** 2)) + 0.0003
N_PARTICLES = GRID_N**2 * 2 + (GRID_N - 1) ** 2

# ---- pool (all sizes in m) ------------------------------------------------------------------------
FLOOR_THICKNESS = 0.01
WALL_THICKNESS = 0.01
WALL_HEIGHT = 0.06  # above the floor's top
POOL_INNER_HALF = GRID_N * _SPACING / 2  # half side of the square inner footprint
#: height of the bed's surface (top of the top layer) above the pool pose (the floor's underside)
SURFACE_HEIGHT = FLOOR_THICKNESS + 2 * _LAYER_DZ + 2 * PARTICLE_RADIUS

# ---- scoop, in its own frame (= the TCP frame: z along the gripper's approach axis) ---------------
HAND_TO_TCP = 0.1034  # Panda: TCP is 0.1034 m along the hand link's z axis
SCOOP_DEPTH = 0.083  # z of the bottom plate's outer (lower) face
SCOOP_HALF_LENGTH = 0.03  # along x (the digging direction); open at +x
SCOOP_HALF_WIDTH = 0.025
SCOOP_WALL = 0.02  # wall height above the plate
#: a light tool squeezed between the jammed bed and the hand makes PhysX's joint yield (measured:
#: 14 mm / 11 deg at 500 kg/m^3); a steel-like density keeps it within ~1 mm
SCOOP_DENSITY = 8000.0
TIP_LOCAL = np.array([SCOOP_HALF_LENGTH, 0.0, SCOOP_DEPTH])  # front bottom edge midpoint

# ---- randomisation ranges --------------------------------------------------------------------------
#: the pool lies to the left or right of the rest TCP (|y| in POOL_ABS_Y_RANGE) so that the
#: approach is a real motion: with y in [-0.1, 0.1] the start was within the 2 cm segmentation
#: threshold of the pre-dig point in 3 of 99 seeds; farther out in x (0.07-0.13) the arm could
#: not push the scoop into the bed (it lost ~25 deg of pitch)
POOL_X_RANGE = (-0.04, 0.04)
POOL_ABS_Y_RANGE = (0.05, 0.12)
TARGET_DEPTH_RANGE = (0.008, 0.018)

# ---- the expert's motion, shared by the env (waypoints in the state) and the expert ------------
DIG_PITCH_DEG = 30.0  # scoop front edge tilted down by this angle while digging
LIFT_PITCH_DEG = -25.0  # tilted back (front edge up) after the lift, so the spheres stay in
#: the dig goal (dig_point) puts the tip this much below the target depth; the expert commands a
#: further DIG_OVERSHOOT (nodeil.experts.excavating_expert): in the jammed bed the TCP lags its
#: command by 0.5-2 cm, so the reached TCP ends near the goal and the demo's dig skill ends there
DIG_MARGIN = 0.004
PREDIG_TIP_DX, PREDIG_TIP_HEIGHT = -0.045, 0.03  # tip position rel. to the pool centre / surface
#: -0.01 (was -0.02): in the bed the TCP slides forward more easily than down, so the state-feedback
#: expert (nodeil.experts.excavating_feedback) reaches the dig depth ~1 cm in front of the old dig
#: point; here the dig point lies on its path (closest approach 7-12 mm, well inside the
#: segmentation threshold of 20 mm) and the scripted expert still digs, drags and lifts
DIG_TIP_DX = -0.01
LIFT_TIP_DX, LIFT_TIP_HEIGHT = 0.02, 0.10

_Q_DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # TCP pointing down, TCP x = world x


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def scoop_quat(pitch_deg: float) -> np.ndarray:
    """TCP/scoop orientation (wxyz, world): pointing down, front edge tilted down by ``pitch_deg``.

    A rotation about world +y by +pitch turns the scoop's +x (its open front) downwards."""
    h = np.radians(pitch_deg) / 2
    return quat_mul(np.array([np.cos(h), 0.0, np.sin(h), 0.0]), _Q_DOWN)


def tcp_for_tip(tip: np.ndarray, q: np.ndarray) -> np.ndarray:
    """TCP position that puts the scoop tip at ``tip`` with orientation ``q``."""
    return np.asarray(tip) - quat_to_matrix(q) @ TIP_LOCAL


def waypoints(pool_p: np.ndarray, target_depth: float) -> dict[str, np.ndarray]:
    """The expert's TCP waypoints (world) for a pool at ``pool_p`` and a target depth."""
    surface = pool_p[2] + SURFACE_HEIGHT
    q_dig, q_lift = scoop_quat(DIG_PITCH_DEG), scoop_quat(LIFT_PITCH_DEG)
    predig_tip = np.array([pool_p[0] + PREDIG_TIP_DX, pool_p[1], surface + PREDIG_TIP_HEIGHT])
    dig_tip = np.array([pool_p[0] + DIG_TIP_DX, pool_p[1], surface - target_depth - DIG_MARGIN])
    lift_tip = np.array([pool_p[0] + LIFT_TIP_DX, pool_p[1], surface + LIFT_TIP_HEIGHT])
    return {"predig_point": tcp_for_tip(predig_tip, q_dig), "dig_point": tcp_for_tip(dig_tip, q_dig),
            "lift_point": tcp_for_tip(lift_tip, q_lift)}


@register_task
class Excavating(Task):
    name = "excavating"
    env_id = "NodeilExcavating-v1"
    skills = ("approach", "dig", "lift")
    #: the paper's g: the object's or target's pose
    paper_goal_parts = ("pool_pose", "pool_pose", "pool_pose")
    segmentation_rule = "distance"
    high_precision = False
    planner_control_mode = "pd_ee_pose"
    state_parts = (
        StatePart("tcp_pose", 7, "pose"),
        StatePart("tcp_velocity", 6, "twist"),
        StatePart("pool_pose", 7, "pose"),
        StatePart("target_depth", 1, "scalar"),
        StatePart("predig_point", 3, "pos"),
        StatePart("dig_point", 3, "pos"),
        StatePart("lift_point", 3, "pos"),
    )
    quat_refs = {
        "tcp_pose": scoop_quat(DIG_PITCH_DEG / 2),  # between the rest pose and the dig pose
        "pool_pose": np.array([1.0, 0.0, 0.0, 0.0]),
        "action": scoop_quat(DIG_PITCH_DEG / 2),
    }
    workspace_low = np.array([-0.25, -0.35, 0.0])
    workspace_high = np.array([0.25, 0.35, 0.45])

    def env_kwargs(self) -> dict[str, Any]:
        return {}

    def state(self, env) -> np.ndarray:
        base = env.unwrapped
        tcp = env_numpy(base.agent.tcp.pose.raw_pose)
        vel = np.concatenate([env_numpy(base.agent.tcp.linear_velocity), env_numpy(base.agent.tcp.angular_velocity)])
        wp = base.waypoints
        return np.concatenate([
            tcp[:3], self._aligned("tcp_pose", tcp[3:]), vel,
            base.pool_p, [1.0, 0.0, 0.0, 0.0], [base.target_depth],
            wp["predig_point"], wp["dig_point"], wp["lift_point"],
        ]).astype(np.float64)

    def goal(self, x: Any, skill: int) -> Any:
        part = ("predig_point", "dig_point", "lift_point")[min(skill, 2)]
        return x[..., self.part_slice(part)]

    def metrics(self, env, info: dict | None = None) -> dict[str, float]:
        """success: the scoop tip went more than target_depth below the bed's surface inside the
        pool at some step so far (latched; the paper's depth criterion). translation_error_m: the
        smallest distance (m) the tip came to that success region so far (0 iff success: how far
        the deepest dig stayed short). rotation_error_deg: the angle (deg) between the scoop's
        orientation at that closest approach and the intended attack orientation (pointing down,
        front edge tilted down by DIG_PITCH_DEG). lifted_particles: spheres in the scoop above
        the bed now (the expert digs, drags and lifts; evaluation stops at the first success, so
        this is an extra, not part of success)."""
        base = env.unwrapped
        if info is None:  # env.step's evaluate() has already updated the latch with this state
            base.evaluate()  # updates the latch / closest approach with the current state
        rot = float(quat_angle_deg(base.best_quat, scoop_quat(DIG_PITCH_DEG)))
        return {"success": float(base.reached), "translation_error_m": float(base.best_region_dist),
                "rotation_error_deg": rot, "lifted_particles": float(base.lifted_particles())}
