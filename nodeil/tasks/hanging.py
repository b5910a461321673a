"""Hanging: carry a towel strip held at its middle over a horizontal rod and let go (paper Sec. IV-A).

ManiSkill3 has no cloth, so the towel is a strip of ``N_LINKS`` capsules, each one lying across
the strip (parallel to the rod), joined by revolute joints about that same axis: a towel strip
bends easily about its width and hardly at all in its own plane, so one bending axis per joint is
the physical model, not a simplification of it. Each joint has a weak spring (``BEND_STIFFNESS``)
towards straight plus damping, and the links feel air drag (link damping): held at its middle the
strip droops into a tent (an inverted V) that the rod can enter from below, and lying on the rod
it drapes the same way. The strip is one
free-floating articulation (reduced coordinates: stable at 5 substeps per control step) whose root
is the middle link, fixed below the TCP by a locked drive (``nodeil.tasks.tools.attach_rigidly``).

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
"""

from __future__ import annotations

from typing import Any

import numpy as np
import sapien
import torch
from mani_skill.agents.robots import Panda
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.registration import register_env
from mani_skill.utils.scene_builder.table import TableSceneBuilder
from mani_skill.utils.structs import Actor, Articulation, Pose
from mani_skill.utils.structs.types import SceneConfig, SimConfig

from nodeil.tasks.base import StatePart, Task, register_task
from nodeil.tasks.tools import attach_rigidly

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

# Static droop of one branch held level at the middle (joint angles, rad, root outwards), as the
# simulator settles it: the joint drives are effectively much softer than rigid-link statics with
# BEND_STIFFNESS predicts (~60x at the root joint; cause not found), so it is measured, not derived.
# Regenerate after changing the strip's constants: ``python -m nodeil.tasks.hanging`` prints it.
REST_BEND: tuple[float, ...] = (0.3262, 0.1605, 0.1319, 0.1070, 0.0857, 0.0675, 0.0522, 0.0394, 0.0286, 0.0198, 0.0126, 0.0071,
                              0.0032, 0.0008, 0.0000)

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


def _np(t: Any) -> np.ndarray:
    return t.detach().cpu().numpy()[0] if isinstance(t, torch.Tensor) else np.asarray(t)


def yaw_quat(yaw: float) -> np.ndarray:
    """wxyz quaternion of a rotation by ``yaw`` (rad) about the world z axis."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of wxyz quaternions (4,)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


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


@register_env("NodeilHanging-v1", max_episode_steps=150)
class HangingEnv(BaseEnv):
    """Hang a towel strip (a chain of capsules held at its middle) over a rod on two posts."""

    SUPPORTED_ROBOTS = ["panda"]
    agent: Panda

    def __init__(self, *args, robot_uids="panda", num_envs=1, **kwargs):
        if num_envs != 1:  # release toggles one PhysX joint and the waypoints are numpy: CPU, one env
            raise ValueError(f"NodeilHanging-v1 supports num_envs=1 only (got {num_envs})")
        super().__init__(*args, robot_uids=robot_uids, num_envs=num_envs, **kwargs)

    @property
    def _default_sim_config(self):
        # small links: ManiSkill's default 2 cm contact offset would pair every link with its
        # neighbours' neighbours and the rod from far away (slower, no more accurate)
        return SimConfig(scene_config=SceneConfig(contact_offset=0.005))

    @property
    def _default_sensor_configs(self):
        pose = sapien_utils.look_at([0.3, -0.6, 0.5], [0.0, 0.0, 0.25])
        return [CameraConfig("base_camera", pose, 128, 128, np.pi / 2, 0.01, 100)]

    @property
    def _default_human_render_camera_configs(self):
        # from the side, nearly along the rod: the draped strip is seen in profile
        pose = sapien_utils.look_at([0.75, -0.95, 0.8], [-0.05, 0.0, 0.3])
        return CameraConfig("render_camera", pose, 512, 512, 0.9, 0.01, 100)

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose(p=[-0.615, 0, 0]))

    # ---- scene -------------------------------------------------------------------------------
    def _load_scene(self, options: dict):
        self.table_scene = TableSceneBuilder(env=self, robot_init_qpos_noise=0.0)
        self.table_scene.build()
        self.rod = self._build_rod()
        self.towel = self._build_towel()
        hand = self.agent.robot.links_map["panda_hand"]
        # the towel's root frame: below the TCP, turned upright (z up) so its x axis runs along the strip
        self._hold_in_hand = sapien.Pose(p=[0, 0, HAND_TO_TCP + HOLD_DROP], q=[0, 1, 0, 0])
        self.hold_drive = attach_rigidly(self.scene, hand, self._hold_in_hand, self.towel.root)
        # the drive holds the towel, not the fingers: finger contacts would fight the drive and
        # keep the strip jittering. A shared group-2 bit disables towel-hand collisions.
        for link in self.towel.links:
            link.set_collision_group_bit(2, NO_HAND_COLLISION_BIT, 1)
        for name in ("panda_hand", "panda_leftfinger", "panda_rightfinger", "panda_hand_tcp"):
            self.agent.robot.links_map[name].set_collision_group_bit(2, NO_HAND_COLLISION_BIT, 1)

    def _material(self, color: str) -> sapien.render.RenderMaterial:
        return sapien.render.RenderMaterial(base_color=sapien_utils.hex2rgba(color), roughness=0.6, specular=0.3)

    def _build_rod(self) -> Actor:
        b = self.scene.create_actor_builder()
        along_y = sapien.Pose(q=yaw_quat(np.pi / 2))  # capsules lie along their x axis
        mat = sapien.physx.PhysxMaterial(TOWEL_FRICTION, TOWEL_FRICTION, 0.0)
        b.add_capsule_collision(along_y, ROD_RADIUS, ROD_HALF_LENGTH, material=mat)
        b.add_capsule_visual(along_y, ROD_RADIUS, ROD_HALF_LENGTH, material=self._material("#B0B7BF"))
        for s in (-1, 1):
            post = sapien.Pose(p=[0, s * (ROD_HALF_LENGTH + POST_HALF), -POST_LENGTH / 2 + ROD_RADIUS])
            half = [POST_HALF, POST_HALF, POST_LENGTH / 2]
            b.add_box_collision(post, half)
            b.add_box_visual(post, half, material=self._material("#6B4F3A"))
        b.initial_pose = sapien.Pose(p=[0.05, 0, 0.23])
        return b.build_kinematic("rod")

    def _build_towel(self) -> Articulation:
        b = self.scene.create_articulation_builder()
        mat = sapien.physx.PhysxMaterial(TOWEL_FRICTION, TOWEL_FRICTION, 0.0)
        across = sapien.Pose(q=yaw_quat(np.pi / 2))  # capsule (and revolute) x axis -> link y axis
        colors = ("#D94F4F", "#F2E8DA")

        def add_link(parent, index: int, side: int):
            lb = b.create_link_builder(parent)
            lb.set_name(f"towel_link_{index}")
            lb.add_capsule_collision(across, LINK_RADIUS, LINK_HALF_WIDTH, material=mat, density=LINK_DENSITY)
            lb.add_capsule_visual(across, LINK_RADIUS, LINK_HALF_WIDTH, material=self._material(colors[index % 2]))
            if parent is not None:
                lb.set_joint_name(f"towel_joint_{index}")
                lb.set_joint_properties("revolute", [[-BEND_LIMIT, BEND_LIMIT]],
                                        sapien.Pose(p=[side * LINK_PITCH / 2, 0, 0], q=across.q),
                                        sapien.Pose(p=[-side * LINK_PITCH / 2, 0, 0], q=across.q),
                                        friction=0.0, damping=BEND_DAMPING)
            return lb

        mid = N_LINKS // 2
        root = add_link(None, mid, 0)
        for side in (1, -1):  # two branches outward from the middle: +x side, then -x side
            parent = root
            for k in range(1, mid + 1):
                parent = add_link(parent, mid + side * k, side)
        b.initial_pose = sapien.Pose(p=[0, 0, 0.5])
        towel = b.build(name="towel", fix_root_link=False)
        for joint in towel.active_joints:
            joint.set_drive_properties(BEND_STIFFNESS, BEND_DAMPING)
            joint.set_drive_target(0.0)
        for link in towel.links:
            link.set_linear_damping(LINK_LINEAR_DAMPING)
            link.set_angular_damping(LINK_ANGULAR_DAMPING)
        # the raw PhysX link bodies, ordered along the strip (builder order is middle first):
        # reading them directly is ~10x faster than 31 batched ManiSkill pose queries
        by_name = {link.name: link._bodies[0] for link in towel.links}
        self._link_bodies = [by_name[f"towel_link_{i}"] for i in range(N_LINKS)]
        # the strip starts in its static droop (not straight), so an episode starts (nearly) at rest
        bend = np.asarray(REST_BEND)
        mid = N_LINKS // 2
        # a positive angle about the link y axis turns the +x branch down and the -x branch up
        angle = {f"towel_joint_{mid + k}": bend[k - 1] for k in range(1, mid + 1)}
        angle.update({f"towel_joint_{mid - k}": -bend[k - 1] for k in range(1, mid + 1)})
        self._rest_qpos = np.array([angle[j.name] for j in towel.active_joints])
        return towel

    # ---- episode -----------------------------------------------------------------------------
    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            self.table_scene.initialize(env_idx)
            rng = self._batched_episode_rng[env_idx]
            rod_p = np.array([rng.uniform(*ROD_X_RANGE)[0], rng.uniform(*ROD_Y_RANGE)[0], rng.uniform(*ROD_Z_RANGE)[0]])
            rod_yaw = float(rng.uniform(*ROD_YAW_RANGE)[0])
            qpos = START_QPOS.copy()
            qpos[:7] += rng.normal(0.0, START_QPOS_NOISE, size=(7,))[0]
            if options.get("level_start"):  # calibration (measure_rest_bend): TCP exactly level
                qpos = START_QPOS.copy()
            self.rod_p, self.rod_yaw = rod_p, rod_yaw
            self.rod_q = yaw_quat(rod_yaw)
            self.waypoints = waypoints(rod_p)
            self.rod.set_pose(Pose.create_from_pq(p=torch.tensor(rod_p[None], dtype=torch.float32),
                                                  q=torch.tensor(self.rod_q[None], dtype=torch.float32)))
            self.agent.robot.set_qpos(torch.tensor(qpos[None], dtype=torch.float32))
            self.agent.robot.set_qvel(torch.zeros((1, 9)))
            self.agent.robot.set_pose(sapien.Pose([-0.615, 0, 0]))
            self._hold()
            # the strip starts in its static droop where the hand holds it, at rest
            hand = self.agent.robot.links_map["panda_hand"]
            self.towel.set_root_pose(hand.pose * Pose.create(self._hold_in_hand))
            n = len(self.towel.active_joints)
            self.towel.set_qpos(torch.tensor(self._rest_qpos[None], dtype=torch.float32))
            self.towel.set_qvel(torch.zeros((1, n)))
            self.towel.set_root_linear_velocity(torch.zeros((1, 3)))
            self.towel.set_root_angular_velocity(torch.zeros((1, 3)))
            self.released = False
            self.steps_since_release = 0
            self.step_speed = 0.0
            self.slow_steps = 0

    def _hold(self) -> None:
        for d in self.hold_drive._objs:
            for axis in ("x", "y", "z"):
                getattr(d, f"set_limit_{axis}")(0.0, 0.0)
            d.set_limit_twist(0.0, 0.0)
            d.set_limit_cone(0.0, 0.0)

    def release(self) -> None:
        """Unlock the drive holding the towel (idempotent); the towel is then free."""
        if self.released:
            return
        for d in self.hold_drive._objs:
            for axis in ("x", "y", "z"):
                getattr(d, f"set_limit_{axis}")(-np.inf, np.inf)
            d.set_limit_twist(-np.inf, np.inf)
            d.set_limit_cone(np.pi, np.pi)
        self.released = True

    def _step_action(self, action):
        # the release is decided by the command of this step, before its physics substeps
        if action is not None and not isinstance(action, dict):
            a = action.detach().cpu().numpy() if isinstance(action, torch.Tensor) else np.asarray(action)
            if float(a.reshape(-1)[-1]) > 0:
                self.release()
        before = self.link_positions()
        out = super()._step_action(action)
        # mean speed over the control step, not the instantaneous one: the stiff, light links carry
        # a sub-millimetre numerical vibration (~0.03 m/s) even when the strip is at rest
        self.step_speed = float(np.linalg.norm(self.link_positions() - before, axis=1).max()) * self.control_freq
        # a swinging strip is slow for a moment at each turning point: rest means several slow steps
        self.slow_steps = self.slow_steps + 1 if self.step_speed < REST_SPEED else 0
        if self.released:
            self.steps_since_release += 1
        return out

    # ---- geometry / success ------------------------------------------------------------------
    def link_positions(self) -> np.ndarray:
        """(N_LINKS, 3) link centres, ordered along the strip."""
        return np.stack([np.asarray(b.entity_pose.p, dtype=np.float64) for b in self._link_bodies])

    def link_speeds(self) -> np.ndarray:
        """(N_LINKS,) link centre speeds (m/s)."""
        return np.array([float(np.linalg.norm(b.linear_velocity)) for b in self._link_bodies])

    def middle_axis(self) -> np.ndarray:
        """Unit direction (3,) of the middle link's capsule axis (across the strip) in the world."""
        q = _np(self.towel.root.pose.q)
        return np.asarray(sapien.Pose(q=q).to_transformation_matrix()[:3, 1])

    def rod_frame(self, p: np.ndarray) -> np.ndarray:
        """Points (..., 3) in the rod's frame: (across the rod, along its axis, up)."""
        d = p - self.rod_p
        a = rod_axis(self.rod_yaw)
        n = np.array([a[1], -a[0], 0.0])
        return np.stack([d @ n, d @ a, d[..., 2]], axis=-1)

    def evaluate(self):
        pts = self.rod_frame(self.link_positions())
        # resting on the rod: some link touches it (between the posts)
        between = np.abs(pts[:, 1]) < ROD_HALF_LENGTH
        on_rod = bool((np.hypot(pts[:, 0], pts[:, 2])[between] < ON_ROD_DIST).any())
        ends_below = bool(pts[0, 2] < -ENDS_BELOW and pts[-1, 2] < -ENDS_BELOW)
        off_ground = bool(self.link_positions()[:, 2].min() > GROUND_CLEARANCE)
        at_rest = self.slow_steps >= REST_STEPS
        settled = self.released and self.steps_since_release >= SETTLE_STEPS
        success = bool(settled and at_rest and on_rod and ends_below and off_ground)
        b = lambda v: torch.tensor([bool(v)])  # noqa: E731
        return {"success": b(success), "released": b(self.released), "on_rod": b(on_rod),
                "ends_below": b(ends_below), "off_ground": b(off_ground), "at_rest": b(at_rest)}

    def _get_obs_extra(self, info: dict):
        obs = dict(tcp_pose=self.agent.tcp.pose.raw_pose)
        if self.obs_mode_struct.use_state:
            f = torch.float32
            pts = self.link_positions()
            obs.update(rod_pose=torch.tensor(np.concatenate([self.rod_p, self.rod_q])[None], dtype=f),
                       carry_point=torch.tensor(self.waypoints["carry_point"][None], dtype=f),
                       release_point=torch.tensor(self.waypoints["release_point"][None], dtype=f),
                       released=torch.tensor([[float(self.released)]], dtype=f),
                       towel_keypoints=torch.tensor(pts[[0, N_LINKS // 2, -1]].reshape(1, -1), dtype=f))
        return obs

    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        # before release: reach the release point (via carrying it there); after release: the
        # success terms, each worth one point; success is worth 6 in all
        if not self.released:
            tcp = _np(self.agent.tcp.pose.p)
            r = 1.0 - np.tanh(5.0 * np.linalg.norm(tcp - self.waypoints["release_point"]))
        else:
            r = 1.0 + sum(float(info[k][0]) for k in ("on_rod", "ends_below", "off_ground", "at_rest"))
        if bool(info["success"][0]):
            r = 6.0
        return torch.tensor([r], dtype=torch.float32)

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        return self.compute_dense_reward(obs, action, info) / 6.0


@register_task
class Hanging(Task):
    name = "hanging"
    env_id = "NodeilHanging-v1"
    skills = ("carry", "release")
    segmentation_rule = "distance"
    feedback_module = "hanging_feedback"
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
        tcp = _np(base.agent.tcp.pose.raw_pose)
        vel = np.concatenate([_np(base.agent.tcp.linear_velocity), _np(base.agent.tcp.angular_velocity)])
        wp = base.waypoints
        return np.concatenate([
            tcp[:3], self._aligned("tcp_pose", tcp[3:]), vel,
            base.rod_p, self._aligned("rod_pose", base.rod_q),
            wp["carry_point"], wp["release_point"], [float(base.released)],
        ]).astype(np.float64)

    def goal(self, x: Any, skill: int) -> Any:
        part = ("carry_point", "release_point")[min(skill, 1)]
        return x[..., self.part_slice(part)]

    def metrics(self, env) -> dict[str, float]:
        """success: released, settled and hanging on the rod (``HangingEnv`` docstring has the
        rule). translation_error_m: horizontal distance (m) of the strip's middle link from the
        rod axis, i.e. how far off-centre the strip hangs (0 = its middle on top of the rod; a
        strip that slid or fell is far off). rotation_error_deg: angle (deg, 0..90) between the
        strip's width direction (the middle link's capsule axis) and the rod axis: how crooked it
        lies across the rod (the TCP yaw error at release, while it is still held). Extras:
        released (0/1), min_link_height_m (lowest link centre above the table)."""
        base = env.unwrapped
        info = base.evaluate()
        pts = base.link_positions()
        mid = base.rod_frame(pts[N_LINKS // 2])
        cos = abs(float(base.middle_axis() @ rod_axis(base.rod_yaw)))
        return {"success": float(bool(info["success"][0])), "translation_error_m": float(abs(mid[0])),
                "rotation_error_deg": float(np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))),
                "released": float(base.released), "min_link_height_m": float(pts[:, 2].min())}

    def run_planner(self, env, seed: int) -> bool:
        from nodeil.experts.hanging_expert import solve_hanging

        return solve_hanging(self, env, seed)


def measure_rest_bend(settle_steps: int = 100) -> np.ndarray:
    """Joint angles (N_LINKS // 2,) of one branch after the strip, held level at its middle from a
    straight start, has settled (mean of the two mirror-image branches)."""
    import gymnasium as gym

    global REST_BEND
    saved, REST_BEND = REST_BEND, (0.0,) * (N_LINKS // 2)
    try:
        env = gym.make("NodeilHanging-v1", obs_mode="state_dict", control_mode="pd_ee_pose", sim_backend="cpu",
                       render_backend="none")
        env.reset(seed=0, options={"level_start": True})
        base: Any = env.unwrapped
        task = Hanging()
        x = task.state(env)
        hold = task.env_action(env, np.concatenate([task.normalize_pos(x[:3]), x[3:7], [-1.0]]))
        for _ in range(settle_steps):
            env.step(hold)
        q = dict(zip([j.name for j in base.towel.active_joints], base.towel.get_qpos()[0].numpy().astype(float)))
        mid = N_LINKS // 2
        bend = np.array([(q[f"towel_joint_{mid + k}"] - q[f"towel_joint_{mid - k}"]) / 2 for k in range(1, mid + 1)])
        env.close()
        return bend
    finally:
        REST_BEND = saved


if __name__ == "__main__":
    print("REST_BEND = (" + ", ".join(f"{v:.4f}" for v in measure_rest_bend()) + ")")
