"""The online environment the simulator-interacting baselines (GAIL, BCO) learn in.

A gymnasium env around a task in ``pd_ee_pose`` (the evaluation's control mode), reset from a
given list of seeds (train demo seeds or fresh ones, never test seeds). Its observation is the
task state x standardised with fixed statistics, plus the one-hot of the current skill (the
segmentation rule is tracked online exactly as in evaluation, nodeil.data.segment.SkillTracker).
Its action a in [-1, 1]^8 maps onto our TCP-pose action u (nodeil.tasks.base.ACTION_DIM) in one
of two frames:

* ``absolute``: a = u (normalised TCP position, wxyz quaternion, gripper flag);
* ``relative``: TCP target = current TCP + a[:3] * pos_scale (m), quaternion = normalise(current
  TCP quaternion + a[3:7] * rot_scale), gripper = a[7]. A Gaussian policy centred on 0 then
  means "hold still" rather than "jump to the workspace centre", which is what lets an RL
  optimiser explore safely from scratch.

The reward is 0: adversarial imitation replaces it with its discriminator's.
"""

from __future__ import annotations

from typing import Any, Literal

import gymnasium as gym
import numpy as np

from nodeil.data.segment import SkillTracker
from nodeil.experts.recording import POLICY_CONTROL_MODE
from nodeil.tasks.base import ACTION_DIM, Task

Frame = Literal["absolute", "relative"]


class ActionFrame:
    """Converts between the env action a (8,) and our raw action u (8,) at state x (D,)."""

    def __init__(self, task: Task, frame: Frame, pos_scale: float, rot_scale: float):
        if frame not in ("absolute", "relative"):
            raise ValueError(f"unknown action frame {frame!r}; allowed: 'absolute', 'relative'")
        self.task, self.frame, self.pos_scale, self.rot_scale = task, frame, pos_scale, rot_scale
        self.tcp = task.part_slice("tcp_pose")

    def to_u(self, x: np.ndarray, a: np.ndarray) -> np.ndarray:
        a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
        if self.frame == "absolute":
            u = a.copy()
            u[3:7] /= max(float(np.linalg.norm(u[3:7])), 1e-9)
            return u
        tcp = x[self.tcp]
        q = tcp[3:7] + a[3:7] * self.rot_scale
        return np.concatenate([self.task.normalize_pos(tcp[:3] + a[:3] * self.pos_scale),
                               q / max(float(np.linalg.norm(q)), 1e-9), a[7:8]])

    def to_a(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The env action that reproduces u (clipped to the action box: offsets beyond the scale are lost)."""
        if self.frame == "absolute":
            return np.clip(u, -1.0, 1.0)
        tcp = x[self.tcp]
        a = np.concatenate([(self.task.denormalize_pos(u[:3]) - tcp[:3]) / self.pos_scale,
                            (u[3:7] - tcp[3:7]) / self.rot_scale, u[7:8]])
        return np.clip(a, -1.0, 1.0)


def skill_onehot(task: Task, skill: int) -> np.ndarray:
    return np.eye(len(task.skills))[skill]


class PolicyEnv(gym.Env):
    """obs = ((x - obs_mean) / obs_std, skill one-hot) float32; action a in [-1, 1]^8; reward 0."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, task: Task, seeds: list[int], max_episode_steps: int, obs_mean: np.ndarray,
                 obs_std: np.ndarray, frame: ActionFrame, settle_tol: float, threshold: float, seed: int = 0):
        if not seeds:
            raise ValueError("PolicyEnv needs at least one reset seed")
        self.task, self.seeds, self.frame = task, list(seeds), frame
        self.max_episode_steps = max_episode_steps
        self.obs_mean, self.obs_std = np.asarray(obs_mean, np.float64), np.asarray(obs_std, np.float64)
        self.settle_tol, self.threshold = settle_tol, threshold
        self.env = task.make_env(POLICY_CONTROL_MODE, max_episode_steps + 10)  # reward "none": unread here
        self.rng = np.random.default_rng(seed)
        n = task.state_dim + len(task.skills)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self.x = np.zeros(task.state_dim)
        self.skill, self.t, self.episode_seed = 0, 0, -1
        self.tracker = SkillTracker(task, settle_tol, threshold)

    def observe(self, x: np.ndarray, skill: int) -> np.ndarray:
        return np.concatenate([(x - self.obs_mean) / self.obs_std, skill_onehot(self.task, skill)]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Reset to a reset seed drawn from ``seeds`` (``seed`` reseeds that draw, as gymnasium expects)."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.episode_seed = int(self.seeds[int(self.rng.integers(len(self.seeds)))])
        self.env.reset(seed=self.episode_seed)
        self.tracker = SkillTracker(self.task, self.settle_tol, self.threshold)
        self.x = self.task.state(self.env)
        self.skill, self.t = self.tracker.observe(self.x), 0
        return self.observe(self.x, self.skill), {"episode_seed": self.episode_seed}

    def step_u(self, u: np.ndarray) -> np.ndarray:
        """Apply a raw TCP-pose action u (8,); advance the skill tracker; return the new state x."""
        self.env.step(self.task.env_action(self.env, u))
        self.tracker.commanded(float(u[-1]))
        self.x = self.task.state(self.env)
        self.skill = self.tracker.observe(self.x)
        self.t += 1
        return self.x

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        x = self.step_u(self.frame.to_u(self.x, action))
        # fixed horizon, no termination on success: a variable horizon would leak the true
        # reward to the discriminator (imitation's variable-horizon warning)
        truncated = self.t >= self.max_episode_steps
        info: dict[str, Any] = {}
        if truncated:
            info["success"] = self.task.metrics(self.env)["success"]
        return self.observe(x, self.skill), 0.0, False, truncated, info

    def close(self) -> None:
        self.env.close()
