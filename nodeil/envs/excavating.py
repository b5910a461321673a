"""ManiSkill env of Excavating: ``NodeilExcavating-v1``, a scoop fixed to the Panda hand and a pool
of rigid spheres (the task, its constants and the expert's waypoints: nodeil.tasks.excavating)."""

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
from mani_skill.utils.structs import Actor, Pose
from mani_skill.utils.structs.types import SceneConfig, SimConfig

from nodeil.envs.tools import attach_rigidly
from nodeil.tasks.base import env_numpy
from nodeil.tasks.excavating import (
    _LAYER_DZ,
    _SPACING,
    FLOOR_THICKNESS,
    GRID_N,
    HAND_TO_TCP,
    N_PARTICLES,
    PARTICLE_RADIUS,
    POOL_ABS_Y_RANGE,
    POOL_INNER_HALF,
    POOL_X_RANGE,
    SCOOP_DENSITY,
    SCOOP_DEPTH,
    SCOOP_HALF_LENGTH,
    SCOOP_HALF_WIDTH,
    SCOOP_WALL,
    SURFACE_HEIGHT,
    TARGET_DEPTH_RANGE,
    TIP_LOCAL,
    WALL_HEIGHT,
    WALL_THICKNESS,
    quat_to_matrix,
    waypoints,
)


@register_env("NodeilExcavating-v1", max_episode_steps=200)
class ExcavatingEnv(BaseEnv):
    """A Panda with a scoop digs into a pool of rigid spheres (single env, CPU sim).

    The success latch and closest approach live in Python attributes, not in the simulator
    state: ``set_state_dict`` does not restore them (nothing in the pipeline needs that)."""

    SUPPORTED_ROBOTS = ["panda"]
    agent: Panda

    def __init__(self, *args, robot_uids="panda", robot_init_qpos_noise=0.02, **kwargs):
        if kwargs.get("num_envs", 1) != 1:
            # the episode's pool pose / depth / success latch are plain Python values, per env 0
            raise ValueError("NodeilExcavating-v1 supports num_envs=1 only (CPU sim, one scene)")
        self.robot_init_qpos_noise = robot_init_qpos_noise
        super().__init__(*args, robot_uids=robot_uids, **kwargs)

    @property
    def _default_sim_config(self):
        # contact offset 0.005 instead of 0.02: ~4x faster with many small spheres (measured)
        return SimConfig(scene_config=SceneConfig(contact_offset=0.005))

    @property
    def _default_sensor_configs(self):
        pose = sapien_utils.look_at(eye=[0.3, 0, 0.6], target=[-0.1, 0, 0.1])
        return [CameraConfig("base_camera", pose=pose, width=128, height=128, fov=np.pi / 2, near=0.01, far=100)]

    @property
    def _default_human_render_camera_configs(self):
        pose = sapien_utils.look_at([0.36, 0.40, 0.40], [-0.05, 0.0, 0.06])
        return CameraConfig("render_camera", pose=pose, width=512, height=512, fov=1.0, near=0.01, far=100)

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose(p=[-0.615, 0, 0]))

    # ---- scene -------------------------------------------------------------------------------
    def _load_scene(self, options: dict):
        self.table_scene = TableSceneBuilder(env=self, robot_init_qpos_noise=self.robot_init_qpos_noise)
        self.table_scene.build()
        self.pool = self._build_pool()
        self.scoop = self._build_scoop()
        hand = self.agent.robot.links_map["panda_hand"]
        self.scoop_drive = attach_rigidly(self.scene, hand, sapien.Pose(p=[0, 0, HAND_TO_TCP]), self.scoop)
        self.particles = self._build_particles()
        self._lattice = self._lattice_positions()

    def _material(self, color: str) -> sapien.render.RenderMaterial:
        return sapien.render.RenderMaterial(base_color=sapien_utils.hex2rgba(color), roughness=0.6, specular=0.3)

    def _build_pool(self) -> Actor:
        b = self.scene.create_actor_builder()
        mat = self._material("#8D99AE")
        h, t = POOL_INNER_HALF, WALL_THICKNESS
        Vec = tuple[float, float, float]
        boxes: list[tuple[Vec, Vec]] = [((0.0, 0.0, FLOOR_THICKNESS / 2), (h + t, h + t, FLOOR_THICKNESS / 2))]
        zc = FLOOR_THICKNESS + WALL_HEIGHT / 2
        for s in (-1, 1):
            boxes.append(((s * (h + t / 2), 0.0, zc), (t / 2, h + t, WALL_HEIGHT / 2)))
            boxes.append(((0.0, s * (h + t / 2), zc), (h, t / 2, WALL_HEIGHT / 2)))
        for p, half in boxes:
            b.add_box_collision(sapien.Pose(p), half_size=half)
            b.add_box_visual(sapien.Pose(p), half_size=half, material=mat)
        b.initial_pose = sapien.Pose(p=[0, 0, 0])
        return b.build_kinematic("pool")

    def _build_scoop(self) -> Actor:
        b = self.scene.create_actor_builder()
        mat = self._material("#E09F3E")
        lx, wy, w, t = SCOOP_HALF_LENGTH, SCOOP_HALF_WIDTH, SCOOP_WALL, 0.0015
        z_plate = SCOOP_DEPTH - t  # centre of the 3 mm plate
        handle_top = 0.015  # clear of the fingertips
        parts = [
            ((0, 0, (handle_top + z_plate) / 2), (0.004, 0.004, (z_plate - handle_top) / 2)),  # handle
            ((0, 0, z_plate), (lx, wy, t)),  # bottom plate
            ((-lx + t, 0, z_plate - w / 2), (t, wy, w / 2)),  # back wall (towards the hand: -z)
            ((0, wy - t, z_plate - w / 2), (lx, t, w / 2)),  # side walls
            ((0, -wy + t, z_plate - w / 2), (lx, t, w / 2)),
        ]
        for p, half in parts:
            b.add_box_collision(sapien.Pose(p), half_size=half, density=SCOOP_DENSITY)
            b.add_box_visual(sapien.Pose(p), half_size=half, material=mat)
        b.initial_pose = sapien.Pose(p=[0, 0, 0.5])
        return b.build("scoop")

    def _lattice_positions(self) -> np.ndarray:
        """Sphere centres relative to the pool pose: a stable three-layer packing."""
        r, s, n = PARTICLE_RADIUS, _SPACING, GRID_N
        g = (np.arange(n) - (n - 1) / 2) * s
        gh = (np.arange(n - 1) - (n - 2) / 2) * s
        z0 = FLOOR_THICKNESS + r
        layers = []
        for grid, z in ((g, z0), (gh, z0 + _LAYER_DZ), (g, z0 + 2 * _LAYER_DZ)):
            xx, yy = np.meshgrid(grid, grid, indexing="ij")
            layers.append(np.stack([xx.ravel(), yy.ravel(), np.full(xx.size, z)], -1))
        return np.concatenate(layers)

    def _build_particles(self) -> Actor:
        mat = self._material("#6B4226")
        physmat = sapien.pysapien.physx.PhysxMaterial(static_friction=0.5, dynamic_friction=0.5, restitution=0.0)
        actors = []
        for i in range(N_PARTICLES):
            b = self.scene.create_actor_builder()
            b.add_sphere_collision(radius=PARTICLE_RADIUS, material=physmat, density=1500)
            b.add_sphere_visual(radius=PARTICLE_RADIUS, material=mat)
            b.initial_pose = sapien.Pose(p=[0.3 + 0.02 * (i % 10), 0.02 * (i // 10), 1.0])
            actors.append(b.build(f"particle_{i}"))
        # the individual actors stay in the state-dict registry (a merged view's velocity getters
        # cover only its first body on the CPU sim); the merged view batches pose get/set
        self._particle_list = actors
        return Actor.merge(actors, "particles")

    # ---- episode -----------------------------------------------------------------------------
    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            self.table_scene.initialize(env_idx)
            rng = self._batched_episode_rng[env_idx]
            px = rng.uniform(*POOL_X_RANGE)[0]
            py = rng.uniform(*POOL_ABS_Y_RANGE)[0] * (1.0 if rng.uniform(0, 1)[0] < 0.5 else -1.0)
            depth = float(rng.uniform(*TARGET_DEPTH_RANGE)[0])
            pool_p = np.array([px, py, 0.0])
            self.pool.set_pose(Pose.create_from_pq(p=torch.tensor(pool_p[None], dtype=torch.float32)))
            self.pool_p = pool_p
            self.target_depth = depth
            self.waypoints = waypoints(pool_p, depth)
            pos = torch.tensor(self._lattice + pool_p, dtype=torch.float32)
            self.particles.set_pose(Pose.create_from_pq(p=pos, q=torch.tensor([[1.0, 0, 0, 0]]).expand(len(pos), 4)))
            for a in self._particle_list:
                a.set_linear_velocity(torch.zeros(3))
                a.set_angular_velocity(torch.zeros(3))
            # place the scoop where the drive holds it (a mismatch would be corrected by force)
            hand = self.agent.robot.links_map["panda_hand"]
            self.scoop.set_pose(hand.pose * Pose.create_from_pq(p=torch.tensor([[0, 0, HAND_TO_TCP]])))
            self.scoop.set_linear_velocity(torch.zeros((1, 3)))
            self.scoop.set_angular_velocity(torch.zeros((1, 3)))
            # the closest approach to the success region so far (see ``evaluate``)
            self.best_region_dist = float("inf")
            self.best_quat = env_numpy(self.scoop.pose.q).astype(np.float64)
            self.reached = False

    # ---- success -----------------------------------------------------------------------------
    @property
    def surface_z(self) -> float:
        return float(self.pool_p[2] + SURFACE_HEIGHT)

    def tip_position(self) -> np.ndarray:
        pose = self.scoop.pose
        return env_numpy(pose.p).astype(np.float64) + quat_to_matrix(env_numpy(pose.q)) @ TIP_LOCAL

    def region_distance(self, tip: np.ndarray) -> float:
        """Euclidean distance (m) from ``tip`` to the success region: inside the pool's inner
        footprint and more than target_depth below the surface (0 inside the region)."""
        out_xy = np.maximum(np.abs(tip[:2] - self.pool_p[:2]) - POOL_INNER_HALF, 0.0)
        above = max(0.0, tip[2] - (self.surface_z - self.target_depth))
        return float(np.sqrt((out_xy**2).sum() + above**2))

    def evaluate(self):
        tip = self.tip_position()
        d = self.region_distance(tip)
        inside = bool(np.all(np.abs(tip[:2] - self.pool_p[:2]) < POOL_INNER_HALF))
        deep = tip[2] < self.surface_z - self.target_depth
        if d < self.best_region_dist:
            self.best_region_dist = d
            self.best_quat = env_numpy(self.scoop.pose.q).astype(np.float64)
        self.reached = self.reached or (inside and deep)
        return {"success": torch.tensor([self.reached]), "tip_region_dist": torch.tensor([d], dtype=torch.float32),
                "best_region_dist": torch.tensor([self.best_region_dist], dtype=torch.float32)}

    def lifted_particles(self) -> int:
        """Spheres inside the scoop's cup (in its frame) and clear of the bed (> 1 radius above)."""
        pose = self.scoop.pose
        rot = quat_to_matrix(env_numpy(pose.q))
        rel = (self.particles.pose.p.detach().cpu().numpy() - env_numpy(pose.p)) @ rot  # rows: scoop-frame coords
        in_cup = ((np.abs(rel[:, 0]) < SCOOP_HALF_LENGTH + PARTICLE_RADIUS) & (np.abs(rel[:, 1]) < SCOOP_HALF_WIDTH)
                  & (rel[:, 2] < SCOOP_DEPTH) & (rel[:, 2] > SCOOP_DEPTH - SCOOP_WALL - 2 * PARTICLE_RADIUS))
        lifted = self.particles.pose.p[:, 2].cpu().numpy() > self.surface_z + PARTICLE_RADIUS
        return int((in_cup & lifted).sum())

    # ---- obs / reward ------------------------------------------------------------------------
    def _get_obs_extra(self, info: dict):
        obs = dict(tcp_pose=self.agent.tcp.pose.raw_pose)
        if self.obs_mode_struct.use_state:
            f = torch.float32
            obs.update(tip_pos=torch.tensor(self.tip_position()[None], dtype=f),
                       pool_pos=torch.tensor(self.pool_p[None], dtype=f),
                       target_depth=torch.tensor([[self.target_depth]], dtype=f),
                       dig_point=torch.tensor(self.waypoints["dig_point"][None], dtype=f))
        return obs

    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        # staged: bring the TCP to the dig point, then the tip into the success region, then the bonus
        tcp = env_numpy(self.agent.tcp.pose.p)
        reach = 1.0 - np.tanh(5.0 * np.linalg.norm(tcp - self.waypoints["dig_point"]))
        depth = 1.0 - np.tanh(20.0 * float(info["tip_region_dist"][0]))
        return torch.tensor([reach + depth + 3.0 * float(info["success"][0])], dtype=torch.float32)

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        return self.compute_dense_reward(obs, action, info) / 5.0
