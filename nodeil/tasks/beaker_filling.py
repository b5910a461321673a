"""Beaker Filling: pour granular material (small rigid spheres) from a hand-held cup into a beaker.

A CPU stand-in for the paper's clay-filling task. The Panda carries an open cup built from five
thin boxes, fixed beyond its fingertips by a locked drive (nodeil.tasks.tools.attach_rigidly; no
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
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mani_skill
import numpy as np
import sapien
import torch
from mani_skill.agents.robots import Panda
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.registration import register_env
from mani_skill.utils.scene_builder.table import TableSceneBuilder
from mani_skill.utils.structs import Pose
from mani_skill.utils.structs.types import SceneConfig, SimConfig

from nodeil.tasks.base import StatePart, Task, register_task
from nodeil.tasks.geometry import normalize_quat
from nodeil.tasks.tools import attach_rigidly

BEAKER_GLB = Path(mani_skill.__file__).parent / "assets" / "deformable_manipulation" / "beaker.glb"
#: the glb's dimensions (read with trimesh): outer radius 1.0, inner 0.876, inner floor at 0.1,
#: height 1.989; scaled to a 6 cm radius, 11.9 cm tall beaker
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
    """TCP orientation (wxyz) for a cup tilted by ``cup_tilt`` rad about world +x (0 = upright)."""
    q = sapien.Pose(q=_quat_about_x(cup_tilt - np.radians(CUP_PRETILT_DEG))) * sapien.Pose(q=TCP_DOWN)
    return normalize_quat(np.asarray(q.q))


#: TCP orientation while carrying the upright cup
TCP_CARRY = tcp_quat_at_tilt(0.0)
#: the cup frame in the TCP frame: CUP_GAP along the TCP z (which points out of the fingertips),
#: rotated so that the cup is upright when the TCP is at TCP_CARRY
CUP_IN_TCP = sapien.Pose(p=[0.0, 0.0, CUP_GAP], q=np.asarray(sapien.Pose(q=TCP_CARRY).inv().q))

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


def prepour_and_pour_tcp(beaker_xy: np.ndarray) -> tuple[sapien.Pose, sapien.Pose, np.ndarray]:
    """TCP poses at the start and end of the pour for a beaker at ``beaker_xy``, and the lip point.

    The pour is a rotation by POUR_ANGLE_DEG about the world x axis through the lip, so the lip
    stays still (PREPOUR_LIP_OFFSET_Y from the beaker axis) while the cup turns over it.
    """
    lip = np.array([beaker_xy[0], beaker_xy[1] + PREPOUR_LIP_OFFSET_Y, BEAKER_HEIGHT + PREPOUR_CLEARANCE])
    cup0 = sapien.Pose(p=lip - LIP_IN_CUP)  # upright cup
    tcp0 = cup0 * CUP_IN_TCP.inv()
    return tcp0, tilt_about_lip(tcp0, lip, np.radians(POUR_ANGLE_DEG)), lip


def tilt_about_lip(tcp0: sapien.Pose, lip: np.ndarray, angle: float) -> sapien.Pose:
    """``tcp0`` rotated by ``angle`` about the world x axis through ``lip``."""
    rot = sapien.Pose(q=_quat_about_x(angle))
    return sapien.Pose(p=lip) * rot * sapien.Pose(p=-lip) * tcp0


@register_env("NodeilBeakerFilling-v1", max_episode_steps=200)
class BeakerFillingEnv(BaseEnv):
    """Carry a cup of spheres to a beaker and pour them in (see the module docstring)."""

    SUPPORTED_ROBOTS = ["panda"]
    agent: Panda

    def __init__(self, *args, n_particles: int = 32, success_fraction: float = 0.9, robot_uids="panda", **kwargs):
        if n_particles < 1 or n_particles > 32:
            raise ValueError(f"n_particles={n_particles}: the cup holds 1..32 spheres (4 x 4 x 2 layers)")
        if kwargs.get("num_envs", 1) != 1:
            raise ValueError("NodeilBeakerFilling-v1 is written for one CPU env (num_envs=1)")
        self.n_particles = n_particles
        self.success_fraction = success_fraction
        super().__init__(*args, robot_uids=robot_uids, **kwargs)

    # ---- configuration -------------------------------------------------------------------------
    @property
    def _default_sim_config(self):
        # 5 mm contact offset for the 5 mm spheres: with ManiSkill's 0.02 m default an expert
        # episode ran at 132 instead of 203 control steps per CPU-second here
        return SimConfig(sim_freq=100, control_freq=20, scene_config=SceneConfig(contact_offset=0.005))

    @property
    def _default_sensor_configs(self):
        pose = sapien_utils.look_at(eye=[0.3, 0, 0.6], target=[-0.1, 0, 0.1])
        return [CameraConfig("base_camera", pose=pose, width=128, height=128, fov=np.pi / 2, near=0.01, far=100)]

    @property
    def _default_human_render_camera_configs(self):
        pose = sapien_utils.look_at(eye=[0.4, -0.12, 0.7], target=[-0.04, -0.06, 0.06])
        return CameraConfig("render_camera", pose=pose, width=512, height=512, fov=1.0, near=0.01, far=100)

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose(p=[-0.615, 0, 0]))

    # ---- scene ---------------------------------------------------------------------------------
    def _load_scene(self, options: dict):
        self.table_scene = TableSceneBuilder(self, robot_init_qpos_noise=0.0)
        self.table_scene.build()
        self.beaker = self._build_beaker()
        self.cup = self._build_cup()
        self._pin = self.agent.robot._objs[0].create_pinocchio_model()
        names = [link.name for link in self.agent.robot._objs[0].links]  # "scene-0-panda_panda_hand_tcp"
        self._tcp_link_index = next(i for i, n in enumerate(names) if n.endswith("panda_hand_tcp"))
        hand_index = next(i for i, n in enumerate(names) if n.endswith("panda_hand"))
        # attach to the hand link (the body that carries the mass) at the TCP frame's offset; link
        # poses are not valid yet at load time, so the fixed hand -> TCP offset comes from
        # forward kinematics
        self._pin.compute_forward_kinematics(np.zeros(9))
        tcp_in_hand = self._pin.get_link_pose(hand_index).inv() * self._pin.get_link_pose(self._tcp_link_index)
        self._cup_in_hand = tcp_in_hand * CUP_IN_TCP
        attach_rigidly(self.scene, self.agent.robot.links_map["panda_hand"], self._cup_in_hand, self.cup)
        mat = sapien.physx.PhysxMaterial(static_friction=0.3, dynamic_friction=0.3, restitution=0.0)
        render = sapien.render.RenderMaterial(base_color=[0.85, 0.45, 0.15, 1.0], roughness=0.6)
        self.particles = []
        for i in range(self.n_particles):
            b = self.scene.create_actor_builder()
            b.add_sphere_collision(radius=PARTICLE_RADIUS, material=mat, density=2000)
            b.add_sphere_visual(radius=PARTICLE_RADIUS, material=render)
            b.initial_pose = sapien.Pose(p=[0.3, 0.3 + 0.02 * i, 0.5])
            particle = b.build(f"particle_{i}")
            # clay does not roll: PhysX spheres have no rolling resistance and kept rolling across
            # the beaker floor at 2-4 cm/s for seconds; angular damping stands in for it
            particle._objs[0].find_component_by_type(sapien.physx.PhysxRigidDynamicComponent).angular_damping = \
                PARTICLE_ANGULAR_DAMPING
            self.particles.append(particle)

    def _build_beaker(self):
        b = self.scene.create_actor_builder()
        mat = sapien.physx.PhysxMaterial(static_friction=0.5, dynamic_friction=0.5, restitution=0.0)
        # the floor reaches 1 cm into the table so that falling spheres cannot tunnel under it
        b.add_box_collision(sapien.Pose(p=[0, 0, (BEAKER_FLOOR - 0.01) / 2]),
                            half_size=[BEAKER_R_OUT, BEAKER_R_OUT, (BEAKER_FLOOR + 0.01) / 2], material=mat)
        t = BEAKER_R_OUT - BEAKER_R_IN
        half_chord = BEAKER_R_OUT * np.tan(np.pi / BEAKER_WALL_BOXES)  # adjacent boxes overlap: no gaps
        for k in range(BEAKER_WALL_BOXES):
            a = 2 * np.pi * k / BEAKER_WALL_BOXES
            pose = sapien.Pose(p=[(BEAKER_R_IN + t / 2) * np.cos(a), (BEAKER_R_IN + t / 2) * np.sin(a), BEAKER_HEIGHT / 2],
                               q=[np.cos(a / 2), 0, 0, np.sin(a / 2)])
            b.add_box_collision(pose, half_size=[t / 2, half_chord, BEAKER_HEIGHT / 2], material=mat)
        b.add_visual_from_file(str(BEAKER_GLB), scale=[BEAKER_SCALE] * 3)
        b.initial_pose = sapien.Pose(p=[0, -0.1, 0])
        return b.build_kinematic("beaker")

    def _build_cup(self):
        b = self.scene.create_actor_builder()
        half_w, half_d, half_t = CUP_W / 2, CUP_D / 2, CUP_T / 2
        render = sapien.render.RenderMaterial(base_color=[0.2, 0.45, 0.8, 1.0], roughness=0.5)
        boxes = [  # (centre, half size) in the cup frame: floor, +-x walls, +-y walls
            ([0, 0, -CUP_D - half_t], [half_w + CUP_T, half_w + CUP_T, half_t]),
            ([half_w + half_t, 0, -half_d], [half_t, half_w + CUP_T, half_d]),
            ([-half_w - half_t, 0, -half_d], [half_t, half_w + CUP_T, half_d]),
            ([0, half_w + half_t, -half_d], [half_w, half_t, half_d]),
            ([0, -half_w - half_t, -half_d], [half_w, half_t, half_d]),
        ]
        for centre, half in boxes:
            b.add_box_collision(sapien.Pose(p=centre), half_size=half, density=300)
            b.add_box_visual(sapien.Pose(p=centre), half_size=half, material=render)
        b.initial_pose = sapien.Pose(p=[0, 0, 0.3])
        return b.build("cup")

    # ---- episodes ------------------------------------------------------------------------------
    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            self.table_scene.initialize(env_idx)
            rng = self._batched_episode_rng[0]
            start = rng.uniform(START_LOW, START_HIGH)
            beaker_xy = rng.uniform(BEAKER_LOW, BEAKER_HIGH)
            self.beaker.set_pose(Pose.create_from_pq(p=[float(beaker_xy[0]), float(beaker_xy[1]), 0.0]))
            qpos = self._ik_start(start)
            self.agent.robot.set_qpos(torch.as_tensor(qpos, dtype=torch.float32)[None])
            self.agent.robot.set_qvel(torch.zeros((1, len(qpos))))
            cup = self.agent.tcp.pose.sp * CUP_IN_TCP
            self.cup.set_pose(Pose.create_from_pq(p=cup.p, q=cup.q))
            self.cup.set_linear_velocity(torch.zeros((1, 3)))
            self.cup.set_angular_velocity(torch.zeros((1, 3)))
            # spheres packed 4 x 4 per layer on the cup floor, 1 mm apart; layers stack straight up
            pitch = 2 * PARTICLE_RADIUS + 0.001
            for i, p in enumerate(self.particles):
                layer, cell = divmod(i, 16)
                row, col = divmod(cell, 4)
                local = [(col - 1.5) * pitch, (row - 1.5) * pitch, -CUP_D + PARTICLE_RADIUS + 0.0005 + layer * pitch]
                world = cup * sapien.Pose(p=local)
                p.set_pose(Pose.create_from_pq(p=world.p))
                p.set_linear_velocity(torch.zeros((1, 3)))
                p.set_angular_velocity(torch.zeros((1, 3)))

    def _ik_start(self, tcp_world: np.ndarray) -> np.ndarray:
        """Joint positions that put the TCP at ``tcp_world`` in the carrying orientation (cup upright)."""
        home = np.array([0.0, np.pi / 8, 0, -np.pi * 5 / 8, 0, np.pi * 3 / 4, np.pi / 4, 0.04, 0.04])
        root = self.agent.robot.pose.sp
        target = root.inv() * sapien.Pose(p=tcp_world, q=TCP_CARRY)
        mask = np.array([1] * 7 + [0, 0], dtype=np.int32)
        q, ok, err = self._pin.compute_inverse_kinematics(self._tcp_link_index, target, initial_qpos=home,
                                                          active_qmask=mask, max_iterations=200)
        if not ok:
            raise RuntimeError(f"no IK solution for the start TCP position {tcp_world} (error {err})")
        return np.asarray(q)

    # ---- task quantities -----------------------------------------------------------------------
    def particle_positions(self) -> np.ndarray:
        """(n_particles, 3) world positions."""
        return np.stack([p._objs[0].pose.p for p in self.particles])

    def particle_speeds(self) -> np.ndarray:
        return np.array([np.linalg.norm(p._objs[0].find_component_by_type(
            sapien.physx.PhysxRigidDynamicComponent).linear_velocity) for p in self.particles])

    def inside_beaker(self, pos: np.ndarray | None = None) -> np.ndarray:
        """(n_particles,) bool: centre within the inner radius and between the floor and the rim."""
        pos = self.particle_positions() if pos is None else pos
        b = np.asarray(self.beaker.pose.sp.p)
        r = np.linalg.norm(pos[:, :2] - b[:2], axis=1)
        z = pos[:, 2] - b[2]
        return (r < BEAKER_R_IN) & (z > BEAKER_FLOOR) & (z < BEAKER_HEIGHT)

    def cup_tilt_deg(self) -> float:
        """Angle (deg) between the cup's up axis and the world's."""
        up = self.cup.pose.sp.to_transformation_matrix()[:3, 2]
        return float(np.degrees(np.arccos(np.clip(up[2], -1.0, 1.0))))

    def lip_position(self) -> np.ndarray:
        return np.asarray((self.cup.pose.sp * sapien.Pose(p=LIP_IN_CUP)).p)

    def targets(self) -> tuple[sapien.Pose, sapien.Pose]:
        """(pre-pour TCP pose, pour-end TCP pose) for the current beaker position."""
        pre, pour, _ = prepour_and_pour_tcp(np.asarray(self.beaker.pose.sp.p[:2]))
        return pre, pour

    def evaluate(self):
        inside = self.inside_beaker()
        frac = float(inside.mean())
        at_rest = bool(self.particle_speeds().max() < REST_SPEED)
        success = frac >= self.success_fraction and at_rest
        return {"success": torch.tensor([success]), "fill_fraction": torch.tensor([frac]),
                "at_rest": torch.tensor([at_rest])}

    def _get_obs_extra(self, info: dict):
        pre, pour = self.targets()
        pos = self.particle_positions()
        return {
            "tcp_pose": self.agent.tcp.pose.raw_pose,
            "beaker_pose": self.beaker.pose.raw_pose,
            "prepour_pose": torch.tensor(np.concatenate([pre.p, pre.q]), dtype=torch.float32)[None],
            "pour_pose": torch.tensor(np.concatenate([pour.p, pour.q]), dtype=torch.float32)[None],
            "cup_tilt": torch.tensor([[np.radians(self.cup_tilt_deg())]], dtype=torch.float32),
            "fill_fraction": info["fill_fraction"].float().reshape(1, 1),
            "particle_centroid": torch.tensor(pos.mean(0), dtype=torch.float32)[None],
        }

    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        """carry: 1 - tanh(5 d) to the pre-pour TCP point; pour: tilt progress once there (<= 1);
        fill: 3 x fraction inside; success: 5."""
        pre, _ = self.targets()
        tcp = self.agent.tcp.pose.sp.p
        d = float(np.linalg.norm(np.asarray(tcp) - np.asarray(pre.p)))
        reward = 1.0 - np.tanh(5.0 * d)
        if d < 0.03:
            reward += 1.0 + min(self.cup_tilt_deg() / POUR_ANGLE_DEG, 1.0)
        reward += 3.0 * float(info["fill_fraction"][0])
        if bool(info["success"][0]):
            reward = 5.0 + 1.0  # above every non-success reward (at most 2 + 3 = 5)
        return torch.tensor([reward], dtype=torch.float32)

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        return self.compute_dense_reward(obs, action, info) / 6.0


def _np(t: Any) -> np.ndarray:
    return t.detach().cpu().numpy()[0] if isinstance(t, torch.Tensor) else np.asarray(t)


@register_task
class BeakerFilling(Task):
    name = "beaker_filling"
    env_id = "NodeilBeakerFilling-v1"
    skills = ("carry", "pour")
    segmentation_rule = "distance"
    feedback_module = "beaker_feedback"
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
        tcp = _np(base.agent.tcp.pose.raw_pose)
        vel = np.concatenate([_np(base.agent.tcp.linear_velocity), _np(base.agent.tcp.angular_velocity)])
        beaker = _np(base.beaker.pose.raw_pose)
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

    def metrics(self, env) -> dict[str, float]:
        """success: >= 90 % of the particles inside the beaker, all at rest (``evaluate``);
        translation error: horizontal distance (m) of the particles' centroid from the beaker
        axis (small when they are in; the cup's offset when nothing was poured; large when they
        spilt); rotation error: how far (deg) the cup's tilt falls short of the pouring angle
        POUR_ANGLE_DEG (0 at or beyond it). Extra: fill_fraction, lip_offset_m (horizontal
        distance of the cup's lip from where the expert pours from)."""
        base = env.unwrapped
        info = base.evaluate()
        axis = np.asarray(base.beaker.pose.sp.p)
        trans = float(np.linalg.norm(base.particle_positions().mean(0)[:2] - axis[:2]))
        _, _, lip_target = prepour_and_pour_tcp(axis[:2])
        lip_offset = float(np.linalg.norm(base.lip_position()[:2] - lip_target[:2]))
        rot = max(0.0, POUR_ANGLE_DEG - base.cup_tilt_deg())
        return {"success": float(bool(info["success"][0])), "translation_error_m": trans,
                "rotation_error_deg": float(rot), "fill_fraction": float(info["fill_fraction"][0]),
                "lip_offset_m": lip_offset}

    def run_planner(self, env, seed: int) -> bool:
        from nodeil.experts.beaker_expert import pour_into_beaker

        return pour_into_beaker(self, env, seed)

