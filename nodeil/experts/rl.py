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
    save_rl_policy(model, cfg.algo, out)
    returns = list(map(float, env.get_episode_rewards()))
    steps = list(np.cumsum(env.get_episode_lengths()).astype(int).tolist())
    env.close()
    return {"steps": steps, "returns": returns}


#: what save_rl_policy writes, and the only thing load_rl_model loads
RL_POLICY_KIND = "nodeil_rl_policy"


def _box(space: Any) -> dict[str, Any]:
    return {"low": space.low.tolist(), "high": space.high.tolist(), "dtype": str(space.dtype)}


def save_rl_policy(model: Any, algo: str, out: Path) -> None:
    """The trained policy as plain data (its weights, its spaces, the algorithm's name), atomically.

    Not SB3's ``model.save`` zip: loading that unpickles (cloudpickle) whatever classes and
    functions its ``data`` entry names, so a crafted file runs code before SB3 can say it is not a
    model. This file loads with ``weights_only=True`` (nodeil.pipeline.io.load_torch), and the policy is
    rebuilt from our own code."""
    import torch

    from nodeil.pipeline.io import atomic_path

    payload = {"kind": RL_POLICY_KIND, "algo": algo, "observation_space": _box(model.observation_space),
               "action_space": _box(model.action_space), "policy": model.policy.state_dict()}
    with atomic_path(out) as tmp:
        torch.save(payload, tmp)


def load_rl_model(path: Path | None) -> Any:
    """The RL expert's policy (an SB3 policy: ``predict(obs, deterministic=True)``), rebuilt from
    ``save_rl_policy``'s plain data; anything else (an SB3 zip, a tampered or foreign file) is
    refused without running any of its code."""
    from gymnasium.spaces import Box
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.sac.policies import SACPolicy

    from nodeil.pipeline.io import load_torch

    if path is None or not Path(path).exists():
        raise FileNotFoundError(f"RL expert checkpoint {path} is missing: run the expert stage with expert.source=rl")
    try:
        ck = load_torch(path)
    except Exception as e:  # not a torch archive (an SB3 zip), code in its pickle, truncated ...
        raise ValueError(f"RL expert checkpoint {path} is not one the expert stage wrote ({type(e).__name__}: "
                         f"{str(e).splitlines()[0][:160] if str(e) else ''}); rerun the expert stage") from None
    if not isinstance(ck, dict) or ck.get("kind") != RL_POLICY_KIND or ck.get("algo") not in ("sac", "ppo"):
        raise ValueError(f"RL expert checkpoint {path} is not one the expert stage wrote (kind "
                         f"{ck.get('kind') if isinstance(ck, dict) else type(ck).__name__!r}); rerun the expert stage")
    obs_space, act_space = (Box(np.array(b["low"], dtype=b["dtype"]), np.array(b["high"], dtype=b["dtype"]),
                                dtype=b["dtype"]) for b in (ck["observation_space"], ck["action_space"]))
    cls: Any = SACPolicy if ck["algo"] == "sac" else ActorCriticPolicy
    policy = cls(obs_space, act_space, lambda _: 0.0)
    policy.load_state_dict(ck["policy"])
    policy.set_training_mode(False)
    return policy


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
