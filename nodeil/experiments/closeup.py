"""A second camera for the videos stage that frames each task's target from close by.

At the overview camera's scale the peg is a few pixels wide, so a success and a near miss look
alike (issue 30, item 10). ``CloseupTask(task)`` is the task with render envs that also carry a
``closeup`` camera looking at the target (the hole, the slot, the beaker mouth, the bed's surface,
the rod) from 0.3-0.45 m. The camera is one of the env's human render cameras, so ManiSkill's
``render_rgb_array`` renders it with the overview and tiles the two side by side (overview on the
left): every frame ``nodeil.experiments.videos.film_rollout`` takes, its last state included, carries
both views, with no change to nodeil.evaluate, nodeil.envs or nodeil.tasks, on which every
evaluating stage's committed outputs depend.

The camera is placed at each reset, from the task's state: the target is fixed for an episode (a
kinematic box, board, beaker, pool or rod), so a still camera keeps it framed while the object
comes in. Peg Insertion rebuilds its scene at every reset (ManiSkill's reconfiguration), which
drops every camera added to the old scene, so the camera is added again whenever it is missing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from nodeil.tasks.excavating import SURFACE_HEIGHT
from nodeil.tasks.geometry import quat_rotate

#: the close-up's name among the env's human render cameras, and the overview's (every nodeil env's)
CAMERA, OVERVIEW = "closeup", "render_camera"


def at_part(part: str, up: float | str = 0.0) -> Callable[[Any, np.ndarray], np.ndarray]:
    """The target at the position of state part ``part`` raised by ``up`` (m, or the name of the
    scalar state part that holds it)."""
    def target(task: Any, x: np.ndarray) -> np.ndarray:
        lift = float(x[task.part_slice(up)][0]) if isinstance(up, str) else up
        return x[task.part_slice(part)][:3] + np.array([0.0, 0.0, lift])
    return target


def hole_mouth(task: Any, x: np.ndarray) -> np.ndarray:
    """Peg Insertion: the centre of the hole's opening, where the peg enters. The hole frame sits
    at the box's centre with its x axis along the hole, and the box is as deep (2 L) as the peg is
    long (ManiSkill's PegInsertionSide: L = the peg's half-length, head to centre)."""
    hole = x[task.part_slice("hole_pose")]
    half_length = np.linalg.norm(x[task.part_slice("peg_head_pos")] - x[task.part_slice("peg_pose")][:3])
    return hole[:3] - half_length * quat_rotate(hole[3:7], np.array([1.0, 0.0, 0.0]))


@dataclass(frozen=True)
class Framing:
    """Where a task's close-up camera stands: it looks at ``target(task, x)`` (3,), world frame,
    from ``eye`` (m, from that point; in the world frame, or in the frame of state part ``frame``'s
    orientation, so the camera turns with a target whose yaw is random), with vertical field of
    view ``fov`` (rad)."""

    target: Callable[[Any, np.ndarray], np.ndarray]
    eye: tuple[float, float, float]
    fov: float
    frame: str | None = None

    def look_at(self, task: Any, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(eye, target), both (3,), world frame, for the task's state x (state_dim,)."""
        target = self.target(task, x)
        eye = np.asarray(self.eye, float)
        if self.frame is not None:
            eye = quat_rotate(x[task.part_slice(self.frame)][3:7], eye)
        return target + eye, target


# The eyes are in front of the table (+x, facing the robot at x = -0.615), so the arm is behind the
# target rather than between it and the camera, and above the target, looking down on where the
# object comes in (checked on renders: tests/test_closeup.py, and a filmed NODE-IL success and failure)
FRAMINGS: dict[str, Framing] = {
    # the hand holds the peg from above and brings it in along the hole's axis (the hole frame's x;
    # world +y, box yaw pi/2 +- pi/8): seen from about 30 deg off the box face, a little above the peg and
    # from in front of the table (the hole frame's -y), so the hand stays above the line of sight
    # (from the approach side it hid the hole). An inserted peg's orange head is inside the box; one
    # that missed stays in view against the face.
    "peg_insertion": Framing(hole_mouth, eye=(-0.15, -0.24, 0.08), fov=1.0, frame="hole_pose"),
    # from the front, high enough to see into the pocket and the piece lowered into it
    "kits_assembling": Framing(at_part("slot_pose"), eye=(0.20, -0.08, 0.22), fov=0.8),
    # the mouth, seen from above at a slant: the spheres inside and any spilled on the table
    "beaker_filling": Framing(at_part("beaker_pose", "beaker_height"), eye=(0.22, 0.05, 0.22), fov=0.9),
    # the bed's surface from the front: the scoop's dig below it and the lifted spheres
    "excavating": Framing(at_part("pool_pose", SURFACE_HEIGHT), eye=(0.24, 0.0, 0.18), fov=0.9),
    # from the front and a little along the rod, just above it: a strip draped over the rod hangs
    # on both sides, one that fell lies on the table below
    "hanging": Framing(at_part("rod_pose"), eye=(0.40, -0.15, 0.05), fov=1.0),
}


def place(env: gym.Env, task: Any) -> Any:
    """Point ``env``'s close-up camera at the task's target in its current state, adding the
    camera to the scene where it is missing (a fresh scene). The camera (a ManiSkill Camera)."""
    from mani_skill.sensors.camera import Camera, CameraConfig
    from mani_skill.utils import sapien_utils

    base: Any = env.unwrapped
    framing = FRAMINGS[task.name]
    pose = sapien_utils.look_at(*framing.look_at(task, task.state(env)))
    cameras = base.scene.human_render_cameras
    if CAMERA in cameras:
        cameras[CAMERA].camera.set_local_pose(pose.sp)
        return cameras[CAMERA]
    # the overview's size and shader: ManiSkill tiles views of one height side by side
    overview = cameras[OVERVIEW].config
    config = CameraConfig(CAMERA, pose, overview.width, overview.height, framing.fov, overview.near, overview.far,
                          shader_pack=overview.shader_pack)
    cameras[CAMERA] = Camera(config, base.scene)
    return cameras[CAMERA]


class CloseupEnv(gym.Wrapper):
    """A render env whose close-up camera is placed at every reset (``place``); its ``render()``
    (ManiSkill's) then returns the overview and the close-up side by side."""

    def __init__(self, env: gym.Env, task: Any):
        super().__init__(env)
        self.task = task

    def reset(self, **kwargs):
        out = self.env.reset(**kwargs)
        place(self.env, self.task)
        return out


class CloseupTask:
    """``task`` whose render envs are ``CloseupEnv``s; everything else is the task's own (attribute
    look-ups go to it). ``film_rollout`` makes its env through ``task.make_env``, so giving it this
    films both views."""

    def __init__(self, task: Any):
        self.task = task

    def __getattr__(self, name: str) -> Any:
        return getattr(self.task, name)

    def make_env(self, control_mode: str, max_episode_steps: int, render: bool = False,
                 reward_mode: str = "none") -> gym.Env:
        env = self.task.make_env(control_mode, max_episode_steps, render, reward_mode)
        return CloseupEnv(env, self.task) if render else env


def views(frame: np.ndarray, n: int = 2) -> list[np.ndarray]:
    """A render frame (H, n * W, 3) cut into its ``n`` views (H, W, 3), left to right."""
    return np.split(frame, n, axis=1)
