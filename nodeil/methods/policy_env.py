"""The online environment the simulator-interacting baselines (GAIL, BCO) learn in.

A gymnasium env around a task in ``pd_ee_pose`` (the evaluation's control mode), reset from a
given list of seeds (train demo seeds or fresh ones, never test seeds). Its observation is the
declared policy observation (``Task.policy_observation``: the task state x, the current skill's
goal g and the skill's one-hot; the segmentation rule is tracked online exactly as in
evaluation, nodeil.data.segment.SkillTracker), x and g standardised with fixed statistics
(``observation_stats`` over demos: GAIL's split's train demos), the one-hot as is. Why g: every method gets the same
inputs as NODE-IL's Control-NODE, (x, g). No state part is hidden here (``OBS_HIDDEN_PARTS``).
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

from nodeil.data.demos import Demo
from nodeil.data.features import STD_FLOOR
from nodeil.data.segment import SkillTracker
from nodeil.methods.bc import step_skills
from nodeil.tasks.base import ACTION_DIM, POLICY_CONTROL_MODE, Task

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


#: the state parts the online observation leaves out: none (GAIL has no ``hidden_state_parts``
#: option; its observation kept the whole state before the goal was added, and still does)
OBS_HIDDEN_PARTS: list[str] = []


def observation_width(task: Task) -> int:
    """(D + G) + n_skills: the online observation's width (its standardised part + the one-hot)."""
    return task.policy_observation_dim(OBS_HIDDEN_PARTS)


def standardised_observation(task: Task, x: np.ndarray, skills: np.ndarray, relative: bool, mean: np.ndarray,
                             std: np.ndarray) -> np.ndarray:
    """x (n, D), skills (n,) -> (n, D + G + n_skills) float32: ``Task.policy_observation`` with its
    state and goal columns standardised by mean, std (D + G,), the skill one-hot as is."""
    obs = task.policy_observation(x, skills, OBS_HIDDEN_PARTS, relative)
    n = len(mean)
    obs[:, :n] = (obs[:, :n] - mean) / std
    return obs.astype(np.float32)


def observation_stats(task: Task, demos: list[Demo], bounds, indices: list[int], relative: bool
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(D + G,) mean and floored std of the state and goal columns of the observation, over every
    state of the demos ``indices`` (each with its step's skill; the last state with the last step's)."""
    rows = []
    for i in indices:
        d = demos[i]
        skills = step_skills(bounds[i], len(d.actions))
        obs = task.policy_observation(d.states, np.append(skills, skills[-1]), OBS_HIDDEN_PARTS, relative)
        rows.append(obs[:, : obs.shape[1] - len(task.skills)])
    a = np.concatenate(rows)
    return a.mean(0), np.maximum(a.std(0), STD_FLOOR)


class PolicyEnv(gym.Env):
    """obs = standardised_observation(x, skill) (D + G + n_skills,) float32; action a in [-1, 1]^8; reward 0.

    ``goal_relative``: the goal's frame (the method's action frame); obs_mean, obs_std: (D + G,)."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, task: Task, seeds: list[int], max_episode_steps: int, obs_mean: np.ndarray,
                 obs_std: np.ndarray, frame: ActionFrame, settle_tol: float, threshold: float, seed: int = 0,
                 goal_relative: bool = True):
        if not seeds:
            raise ValueError("PolicyEnv needs at least one reset seed")
        n = observation_width(task)
        if np.shape(obs_mean) != (n - len(task.skills),) or np.shape(obs_std) != np.shape(obs_mean):
            raise ValueError(f"obs_mean / obs_std must be ({n - len(task.skills)},) (state + goal, observation_stats); "
                             f"got {np.shape(obs_mean)} / {np.shape(obs_std)}")
        self.goal_relative = goal_relative
        self.task, self.seeds, self.frame = task, list(seeds), frame
        self.max_episode_steps = max_episode_steps
        self.obs_mean, self.obs_std = np.asarray(obs_mean, np.float64), np.asarray(obs_std, np.float64)
        self.settle_tol, self.threshold = settle_tol, threshold
        self.env = task.make_env(POLICY_CONTROL_MODE, max_episode_steps + 10)  # reward "none": unread here
        self.rng = np.random.default_rng(seed)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self.x = np.zeros(task.state_dim)
        self.skill, self.t, self.episode_seed = 0, 0, -1
        self.tracker = SkillTracker(task, settle_tol, threshold)

    def observe(self, x: np.ndarray, skill: int) -> np.ndarray:
        return standardised_observation(self.task, x[None], np.array([skill]), self.goal_relative, self.obs_mean,
                                        self.obs_std)[0]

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
