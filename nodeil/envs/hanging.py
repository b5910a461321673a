"""ManiSkill env of Hanging: ``NodeilHanging-v1``, a towel strip (a chain of capsules) held at its
middle below the TCP and a rod on two posts (the model, the success rule, the constants and the
waypoints: nodeil.tasks.hanging). Run as ``python -m nodeil.envs.hanging`` to re-measure REST_BEND.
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

from nodeil.envs.tools import attach_rigidly
from nodeil.tasks.base import env_numpy
from nodeil.tasks.hanging import (
    BEND_DAMPING,
    BEND_LIMIT,
    BEND_STIFFNESS,
    ENDS_BELOW,
    GROUND_CLEARANCE,
    HAND_TO_TCP,
    HOLD_DROP,
    LINK_ANGULAR_DAMPING,
    LINK_DENSITY,
    LINK_HALF_WIDTH,
    LINK_LINEAR_DAMPING,
    LINK_PITCH,
    LINK_RADIUS,
    N_LINKS,
    NO_HAND_COLLISION_BIT,
    ON_ROD_DIST,
    POST_HALF,
    POST_LENGTH,
    REST_SPEED,
    REST_STEPS,
    ROD_HALF_LENGTH,
    ROD_RADIUS,
    ROD_X_RANGE,
    ROD_Y_RANGE,
    ROD_YAW_RANGE,
    ROD_Z_RANGE,
    SETTLE_STEPS,
    START_QPOS,
    START_QPOS_NOISE,
    TOWEL_FRICTION,
    Hanging,
    rod_axis,
    waypoints,
    yaw_quat,
)

# Static droop of one branch held level at the middle (joint angles, rad, root outwards), as the
# simulator settles it: the joint drives are effectively much softer than rigid-link statics with
# BEND_STIFFNESS predicts (~60x at the root joint; cause not found), so it is measured, not derived.
# Regenerate after changing the strip's constants: ``python -m nodeil.envs.hanging`` prints it.
REST_BEND: tuple[float, ...] = (0.3262, 0.1605, 0.1319, 0.1070, 0.0857, 0.0675, 0.0522, 0.0394, 0.0286, 0.0198, 0.0126,
                                0.0071, 0.0032, 0.0008, 0.0000)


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
        q = env_numpy(self.towel.root.pose.q)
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
            tcp = env_numpy(self.agent.tcp.pose.p)
            r = 1.0 - np.tanh(5.0 * np.linalg.norm(tcp - self.waypoints["release_point"]))
        else:
            r = 1.0 + sum(float(info[k][0]) for k in ("on_rod", "ends_below", "off_ground", "at_rest"))
        if bool(info["success"][0]):
            r = 6.0
        return torch.tensor([r], dtype=torch.float32)

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        return self.compute_dense_reward(obs, action, info) / 6.0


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
    # run through the imported module, not __main__: importing the package registered the env id
    # with *its* HangingEnv (ManiSkill skips a second registration), which reads *its* REST_BEND
    from nodeil.envs.hanging import measure_rest_bend as _measure

    print("REST_BEND = (" + ", ".join(f"{v:.4f}" for v in _measure()) + ")")
