"""Kits Assembling: pick up an L-shaped piece and insert it into the matching pocket of a kit board.

ManiSkill3's ``AssemblingKits-v1`` downloads its meshes at run time, so this env builds everything
from boxes. The piece is an L (a 90 x 25 mm long arm plus a 25 x 35 mm short arm, 40 mm tall): it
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
slot in X-Y, kits_feedback.place_ready), release (open and back off; entered once the piece rests
in the pocket, kits_feedback.release_ready).
Goal g: the piece pose for reach / grasp; for the later skills the TCP pose that puts the piece (as
it sits in the hand) onto the slot frame, slot * piece^-1 * tcp.

State-feedback expert (``expert_action``, ``holding``, ``empty_grasp``): nodeil.experts.kits_feedback.
"""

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

from nodeil.tasks.base import StatePart, Task, register_task
from nodeil.tasks.geometry import quat_angle_deg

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


def _np(t: Any) -> np.ndarray:
    return t.detach().cpu().numpy()[0] if isinstance(t, torch.Tensor) else np.asarray(t)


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
    has_release_skill = True
    entry_rules = {"place": "place_ready", "release": "release_ready"}
    segmentation_rule = "gripper"
    feedback_module = "kits_feedback"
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

    def state(self, env) -> np.ndarray:
        base = env.unwrapped
        tcp = _np(base.agent.tcp.pose.raw_pose)
        vel = np.concatenate([_np(base.agent.tcp.linear_velocity), _np(base.agent.tcp.angular_velocity)])
        piece = _np(base.piece.pose.raw_pose)
        slot = _np(base.slot_pose.raw_pose)
        qpos = _np(base.agent.robot.get_qpos())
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

    def metrics(self, env) -> dict[str, float]:
        """success as ``KitsAssemblingEnv.evaluate`` (X-Y < 20 mm, yaw < 10 deg, resting in the pocket,
        released); translation error = X-Y distance (m) between the piece and slot frames; rotation
        error = the full geodesic angle (deg) between the piece and slot orientations (yaw plus any
        tilt). Extra: yaw_error_deg, height_error_m (piece frame above the slot frame)."""
        base = env.unwrapped
        info = base.evaluate()
        rot = float(quat_angle_deg(_np(base.piece.pose.q), _np(base.slot_pose.q)))
        return {"success": float(bool(_np(info["success"]))), "translation_error_m": float(_np(info["xy_error"])),
                "rotation_error_deg": rot, "yaw_error_deg": float(np.degrees(_np(info["yaw_error"]))),
                "height_error_m": float(_np(info["height_error"]))}

    def run_planner(self, env, seed: int) -> bool:
        from nodeil.experts.kits_expert import solve_kits_assembling

        return solve_kits_assembling(env, seed)
