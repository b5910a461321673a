"""ManiSkill env of Beaker Filling: ``NodeilBeakerFilling-v1`` (the task, its constants and its
state: nodeil.tasks.beaker_filling), plus the mount and pour geometry computed with SAPIEN poses.

``CUP_IN_TCP``, ``prepour_and_pour_tcp`` and ``tilt_about_lip`` live here rather than with the
constants because they are SAPIEN float32 poses, and the env's state (its pre-pour / pour targets)
and the experts rely on exactly those values.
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

from nodeil.envs.tools import attach_rigidly
from nodeil.tasks.beaker_filling import (
    BEAKER_FLOOR,
    BEAKER_HEIGHT,
    BEAKER_HIGH,
    BEAKER_LOW,
    BEAKER_R_IN,
    BEAKER_R_OUT,
    BEAKER_SCALE,
    BEAKER_WALL_BOXES,
    CUP_D,
    CUP_GAP,
    CUP_T,
    CUP_W,
    LIP_IN_CUP,
    PARTICLE_ANGULAR_DAMPING,
    PARTICLE_RADIUS,
    POUR_ANGLE_DEG,
    REST_SPEED,
    START_HIGH,
    START_LOW,
    TCP_CARRY,
    _quat_about_x,
    prepour_lip,
)

BEAKER_GLB = Path(mani_skill.__file__).parent / "assets" / "deformable_manipulation" / "beaker.glb"
#: the cup frame in the TCP frame: CUP_GAP along the TCP z (which points out of the fingertips),
#: rotated so that the cup is upright when the TCP is at TCP_CARRY
CUP_IN_TCP = sapien.Pose(p=[0.0, 0.0, CUP_GAP], q=np.asarray(sapien.Pose(q=TCP_CARRY).inv().q))


def prepour_and_pour_tcp(beaker_xy: np.ndarray) -> tuple[sapien.Pose, sapien.Pose, np.ndarray]:
    """TCP poses at the start and end of the pour for a beaker at ``beaker_xy``, and the lip point.

    The pour is a rotation by POUR_ANGLE_DEG about the world x axis through the lip, so the lip
    stays still (PREPOUR_LIP_OFFSET_Y from the beaker axis) while the cup turns over it.
    """
    lip = prepour_lip(beaker_xy)
    cup0 = sapien.Pose(p=lip - LIP_IN_CUP)  # upright cup
    tcp0 = cup0 * CUP_IN_TCP.inv()
    return tcp0, tilt_about_lip(tcp0, lip, np.radians(POUR_ANGLE_DEG)), lip


def tilt_about_lip(tcp0: sapien.Pose, lip: np.ndarray, angle: float) -> sapien.Pose:
    """``tcp0`` rotated by ``angle`` about the world x axis through ``lip``."""
    rot = sapien.Pose(q=_quat_about_x(angle))
    return sapien.Pose(p=lip) * rot * sapien.Pose(p=-lip) * tcp0


@register_env("NodeilBeakerFilling-v1", max_episode_steps=200)
class BeakerFillingEnv(BaseEnv):
    """Carry a cup of spheres to a beaker and pour them in (see nodeil.tasks.beaker_filling's docstring)."""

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
            pose = sapien.Pose(p=[(BEAKER_R_IN + t / 2) * np.cos(a), (BEAKER_R_IN + t / 2) * np.sin(a),
                                  BEAKER_HEIGHT / 2],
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
