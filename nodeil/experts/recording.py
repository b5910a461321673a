"""Turn any expert's episode into a TCP-pose demonstration that is consistent with our controller.

The expert runs in its own control mode (the planner in pd_joint_pos, an RL policy in
pd_ee_delta_pose). A wrapper records the TCP pose after every step and the gripper command; each
step's action is relabelled in hindsight as "the TCP pose reached at t+1, gripper command at t".
The relabelled action sequence is then replayed from the same seed in ``pd_ee_pose`` and the
*replayed* states are what we store: demonstrations then show exactly the dynamics the learned
policy will face, and an episode is kept only if the replay succeeds too.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from nodeil.tasks.base import Episode, Task


class TcpRecorder(gym.Wrapper):
    """Records (TCP-pose action label, gripper command) for every env.step of the wrapped env."""

    def __init__(self, env: gym.Env, task: Task):
        super().__init__(env)
        self.task = task
        self.actions: list[np.ndarray] = []

    def reset(self, **kwargs: Any):
        self.actions = []
        return self.env.reset(**kwargs)

    def step(self, action):
        out = self.env.step(action)
        gripper = float(np.asarray(action).reshape(-1)[-1])
        self.actions.append(self.task.tcp_action_from_state(self.task.state(self.env), gripper))
        return out


def replay_tcp_actions(task: Task, env: gym.Env, seed: int, actions: np.ndarray, settle_steps: int = 0) -> Episode:
    """Replay TCP-pose actions open-loop in a pd_ee_pose env from ``seed``; record the states."""
    env.reset(seed=seed)
    states = [task.state(env)]
    acts = list(actions)
    if settle_steps:  # hold the final command so the peg/arm come to rest
        acts += [actions[-1]] * settle_steps
    for u in acts:
        env.step(task.env_action(env, u))
        states.append(task.state(env))
    m = task.metrics(env)
    return Episode(seed=seed, states=np.stack(states), actions=np.stack(acts), success=bool(m["success"]), metrics=m)
