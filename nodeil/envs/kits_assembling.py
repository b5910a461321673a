"""ManiSkill env of Kits Assembling: ``NodeilKitsAssembling-v1``, an L-shaped piece and a kit board
with its pocket, all built from boxes (the geometry, randomisation and success rule are described
in the task adapter's module, nodeil.tasks.kits_assembling, which also holds the constants)."""

from __future__ import annotations

from typing import Any

import numpy as np
import sapien
import torch
from mani_skill.agents.robots import Panda
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.envs.utils import randomization
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.registration import register_env
from mani_skill.utils.scene_builder.table import TableSceneBuilder
from mani_skill.utils.structs import Pose
from mani_skill.utils.structs.types import SimConfig

from nodeil.tasks.kits_assembling import (
    BOARD_HALF,
    DEFAULT_CLEARANCE,
    HEIGHT_TOL,
    NOMINAL_BOARD_YAW,
    NOMINAL_PIECE_YAW,
    PIECE_HALF_HEIGHT,
    PIECE_RECTS,
    PLATE_THICKNESS,
    POCKET_DEPTH,
    SLOT_IN_BOARD,
    TILT_TOL_DEG,
    XY_TOL,
    YAW_TOL_DEG,
)


def complement_rects(outer: tuple[float, float], holes: list[tuple[float, float, float, float]]
                     ) -> list[tuple[float, float, float, float]]:
    """Axis-aligned rectangles (x0, x1, y0, y1) tiling the box |x| <= outer[0], |y| <= outer[1]
    minus the union of ``holes`` (x0, x1, y0, y1).

    Grid decomposition on every rectangle edge, then cells merged along x within each row: a
    solid top layer with a pocket (no gaps a piece could wedge into, unlike thin walls)."""
    xs = sorted({-outer[0], outer[0], *[v for h in holes for v in h[:2]]})
    ys = sorted({-outer[1], outer[1], *[v for h in holes for v in h[2:]]})
    out = []
    for y0, y1 in zip(ys[:-1], ys[1:]):
        run: list[float] | None = None
        for x0, x1 in zip(xs[:-1], xs[1:]):
            cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
            solid = not any(h[0] < cx < h[1] and h[2] < cy < h[3] for h in holes)
            if solid and run is None:
                run = [x0, x1]
            elif solid and run is not None:
                run[1] = x1
            elif run is not None:
                out.append((run[0], run[1], y0, y1))
                run = None
        if run is not None:
            out.append((run[0], run[1], y0, y1))
    return out


def _yaw_quat(yaw: torch.Tensor) -> torch.Tensor:
    """(b,) yaw angles -> (b, 4) wxyz quaternions about world z."""
    q = torch.zeros((len(yaw), 4))
    q[:, 0] = torch.cos(yaw / 2)
    q[:, 3] = torch.sin(yaw / 2)
    return q


def _material(color: str) -> sapien.render.RenderMaterial:
    return sapien.render.RenderMaterial(base_color=sapien_utils.hex2rgba(color), roughness=0.6, specular=0.3)


@register_env("NodeilKitsAssembling-v1", max_episode_steps=200)
class KitsAssemblingEnv(BaseEnv):
    """Insert an L-shaped piece into its pocket on a kit board (all geometry from boxes)."""

    SUPPORTED_ROBOTS = ["panda"]
    SUPPORTED_REWARD_MODES = ["normalized_dense", "dense", "sparse", "none"]
    agent: Panda

    def __init__(self, *args, clearance: float = DEFAULT_CLEARANCE, robot_uids: str = "panda",
                 robot_init_qpos_noise: float = 0.02, **kwargs):
        self.clearance = clearance
        self.robot_init_qpos_noise = robot_init_qpos_noise
        super().__init__(*args, robot_uids=robot_uids, **kwargs)

    @property
    def _default_sim_config(self):
        return SimConfig()

    @property
    def _default_sensor_configs(self):
        pose = sapien_utils.look_at([0.3, 0, 0.5], [0, 0, 0])
        return [CameraConfig("base_camera", pose, 128, 128, np.pi / 2, 0.01, 100)]

    @property
    def _default_human_render_camera_configs(self):
        # from the front, low: the piece spawn area and the board in view, and the placed piece visible
        # between the fingers (they close along world y) rather than hidden under the hand
        pose = sapien_utils.look_at([0.45, -0.12, 0.32], [-0.08, 0.02, 0.06])
        return CameraConfig("render_camera", pose, 512, 512, 1, 0.01, 100)

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose(p=[-0.615, 0, 0]))

    # ---- scene ---------------------------------------------------------------------------------
    def _load_scene(self, options: dict):
        self.table_scene = TableSceneBuilder(self, robot_init_qpos_noise=self.robot_init_qpos_noise)
        self.table_scene.build()

        builder = self.scene.create_actor_builder()
        for cx, cy, hx, hy in PIECE_RECTS:
            pose = sapien.Pose([cx, cy, 0])
            half = [hx, hy, PIECE_HALF_HEIGHT]
            builder.add_box_collision(pose, half_size=half)
            builder.add_box_visual(pose, half_size=half, material=_material("#EC7357"))
        builder.initial_pose = sapien.Pose(p=[0, -0.2, PIECE_HALF_HEIGHT])
        self.piece = builder.build("piece")

        c = self.clearance
        sx, sy = SLOT_IN_BOARD
        holes = [(sx + cx - hx - c, sx + cx + hx + c, sy + cy - hy - c, sy + cy + hy + c)
                 for cx, cy, hx, hy in PIECE_RECTS]
        builder = self.scene.create_actor_builder()
        plate_half = [BOARD_HALF[0], BOARD_HALF[1], PLATE_THICKNESS / 2]
        plate_pose = sapien.Pose([0, 0, PLATE_THICKNESS / 2])
        builder.add_box_collision(plate_pose, half_size=plate_half)
        builder.add_box_visual(plate_pose, half_size=plate_half, material=_material("#C9B79C"))
        for x0, x1, y0, y1 in complement_rects(BOARD_HALF, holes):
            pose = sapien.Pose([(x0 + x1) / 2, (y0 + y1) / 2, PLATE_THICKNESS + POCKET_DEPTH / 2])
            half = [(x1 - x0) / 2, (y1 - y0) / 2, POCKET_DEPTH / 2]
            builder.add_box_collision(pose, half_size=half)
            builder.add_box_visual(pose, half_size=half, material=_material("#5B4636"))
        builder.initial_pose = sapien.Pose(p=[0, 0.2, 0])
        self.board = builder.build_kinematic("kit_board")
        # the slot frame in the board frame: where the piece frame is when it rests in the pocket
        self.slot_offset = Pose.create_from_pq(p=[sx, sy, PLATE_THICKNESS + PIECE_HALF_HEIGHT])

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            b = len(env_idx)
            self.table_scene.initialize(env_idx)
            xyz = torch.zeros((b, 3))
            xyz[:, :2] = randomization.uniform(low=torch.tensor([-0.08, -0.22]), high=torch.tensor([0.06, -0.1]),
                                               size=(b, 2))
            xyz[:, 2] = PIECE_HALF_HEIGHT
            yaw = NOMINAL_PIECE_YAW + randomization.uniform(-np.pi / 4, np.pi / 4, size=(b,))
            self.piece.set_pose(Pose.create_from_pq(xyz, _yaw_quat(yaw)))

            xyz = torch.zeros((b, 3))
            xyz[:, :2] = randomization.uniform(low=torch.tensor([-0.06, 0.1]), high=torch.tensor([0.06, 0.2]),
                                               size=(b, 2))
            yaw = NOMINAL_BOARD_YAW + randomization.uniform(-np.pi / 9, np.pi / 9, size=(b,))
            self.board.set_pose(Pose.create_from_pq(xyz, _yaw_quat(yaw)))

    # ---- success -------------------------------------------------------------------------------
    @property
    def slot_pose(self) -> Pose:
        return self.board.pose * self.slot_offset

    def placement_errors(self) -> dict[str, torch.Tensor]:
        """Piece vs slot frame: X-Y distance (m), yaw difference (rad, in [0, pi]), height above the
        slot frame (m), tilt of the piece's z axis (rad)."""
        slot, piece = self.slot_pose, self.piece.pose
        xy = torch.linalg.norm(piece.p[:, :2] - slot.p[:, :2], dim=1)
        rel = (slot.inv() * piece).to_transformation_matrix()  # piece in the slot frame
        yaw = torch.abs(torch.atan2(rel[:, 1, 0], rel[:, 0, 0]))
        height = piece.p[:, 2] - slot.p[:, 2]
        z_axis = piece.to_transformation_matrix()[:, :3, 2]
        tilt = torch.arccos(torch.clamp(z_axis[:, 2], -1.0, 1.0))
        return {"xy": xy, "yaw": yaw, "height": height, "tilt": tilt}

    def evaluate(self) -> dict[str, torch.Tensor]:
        e = self.placement_errors()
        pos_correct = e["xy"] < XY_TOL
        rot_correct = e["yaw"] < np.deg2rad(YAW_TOL_DEG)
        in_slot = (torch.abs(e["height"]) < HEIGHT_TOL) & (e["tilt"] < np.deg2rad(TILT_TOL_DEG))
        is_grasped = self.agent.is_grasping(self.piece)
        return {"success": pos_correct & rot_correct & in_slot & ~is_grasped, "pos_correct": pos_correct,
                "rot_correct": rot_correct, "in_slot": in_slot, "is_grasped": is_grasped,
                "xy_error": e["xy"], "yaw_error": e["yaw"], "height_error": e["height"]}

    def _get_obs_extra(self, info: dict):
        obs: dict[str, Any] = dict(tcp_pose=self.agent.tcp.pose.raw_pose)
        if self.obs_mode_struct.use_state:
            obs.update(
                piece_pose=self.piece.pose.raw_pose,
                slot_pose=self.slot_pose.raw_pose,
                tcp_to_piece_pos=self.piece.pose.p - self.agent.tcp.pose.p,
                piece_to_slot_pos=self.slot_pose.p - self.piece.pose.p,
                is_grasped=info["is_grasped"].float(),
            )
        return obs

    # ---- reward --------------------------------------------------------------------------------
    #: the dense reward's value on success; every other state scores below it (at most 5)
    MAX_REWARD = 6.0

    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        """Staged: reach the piece (<= 1), grasp it (+1), carry it over the slot in X-Y, height and
        yaw while grasped or once aligned (<= 2), rest it aligned in the pocket and let go (+1)."""
        tcp_to_piece = torch.linalg.norm(self.piece.pose.p - self.agent.tcp.pose.p, dim=1)
        reward = 1 - torch.tanh(5 * tcp_to_piece)
        grasped = info["is_grasped"]
        reward = reward + grasped.float()
        xy, yaw = info["xy_error"], info["yaw_error"]
        height = torch.clamp(info["height_error"], min=0.0)
        aligned = info["pos_correct"] & info["rot_correct"]
        place = (1 - torch.tanh(5 * (xy + height))) + (1 - yaw / np.pi)
        reward = reward + place * (grasped | aligned).float()
        reward = reward + (aligned & info["in_slot"] & ~grasped).float()
        reward[info["success"]] = self.MAX_REWARD
        return reward

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        return self.compute_dense_reward(obs=obs, action=action, info=info) / self.MAX_REWARD
