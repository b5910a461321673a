"""Stable-Baselines3 RL expert (SAC or PPO on the task's normalised dense reward).

The policy acts in ``expert.rl.control_mode`` (a delta controller RL learns well); demos from it
are relabelled to TCP-pose actions like the planner's (nodeil.experts.recording). On this CPU SAC
learns Peg Insertion's reaching in minutes but not grasping, so the default profile uses the
planner; this path is exercised end to end by the tests with a tiny budget.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from nodeil.config import RLConfig
from nodeil.tasks.base import Task


def make_rl_env(task: Task, control_mode: str, max_episode_steps: int) -> gym.Env:
    import mani_skill.envs  # noqa: F401
    from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper

    import nodeil.envs  # noqa: F401  (registers our env ids)

    env = gym.make(task.env_id, obs_mode="state", control_mode=control_mode, reward_mode="normalized_dense",
                   sim_backend="cpu", render_backend="none", max_episode_steps=max_episode_steps, **task.env_kwargs())
    return CPUGymWrapper(env, ignore_terminations=False)


def train_rl(task: Task, cfg: RLConfig, seed: int, out: Path) -> dict[str, list]:
    """Train, save to ``out`` (atomically), return the learning curve (episode returns)."""
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.monitor import Monitor

    from nodeil.io import atomic_path

    torch.set_num_threads(1)  # 2 threads made SAC 6-7x slower on this 2-core machine
    env: Any = Monitor(make_rl_env(task, cfg.control_mode, cfg.max_episode_steps))
    model: Any
    if cfg.algo == "sac":
        model = SAC("MlpPolicy", env, seed=seed, learning_starts=min(cfg.learning_starts, cfg.total_timesteps),
                    batch_size=256, gamma=0.95, verbose=0, device="cpu")
    else:
        model = PPO("MlpPolicy", env, seed=seed, n_steps=min(1024, max(cfg.total_timesteps, 64)), batch_size=64,
                    verbose=0, device="cpu")
    model.learn(total_timesteps=cfg.total_timesteps, progress_bar=False)
    with atomic_path(out) as tmp:
        model.save(str(tmp))
        saved = Path(str(tmp) + ".zip")
        if saved.exists():  # SB3 appends .zip when the name lacks it
            saved.rename(tmp)
    returns = list(map(float, env.get_episode_rewards()))
    steps = list(np.cumsum(env.get_episode_lengths()).astype(int).tolist())
    env.close()
    return {"steps": steps, "returns": returns}


def load_rl_model(path: Path | None):
    from stable_baselines3 import PPO, SAC

    if path is None or not Path(path).exists():
        raise FileNotFoundError(f"RL expert checkpoint {path} is missing: run the expert stage with expert.source=rl")
    for cls in (SAC, PPO):
        try:
            return cls.load(str(path), device="cpu")
        except (ValueError, KeyError, TypeError):
            continue
    raise ValueError(f"RL expert checkpoint {path} is neither an SB3 SAC nor PPO model")


def run_rl_episode(env: gym.Env, model, seed: int, max_steps: int) -> bool:
    obs, _ = env.reset(seed=seed)
    for _ in range(max_steps):
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        if bool(info.get("success", False)):
            return True
        if terminated or truncated:
            break
    return False
