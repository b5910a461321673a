"""GAIL: adversarial imitation with the ``imitation`` library's GAIL and an SB3 generator.

Why these choices: ``imitation`` 1.0.0 is maintained and works with the installed SB3 2.9.2 /
gymnasium 0.29.1, so we do not hand-write the discriminator game. PPO is its main, tested
generator path and the default here; SAC (the paper's choice: ManiSkill2's GAIL with SAC) is
available as ``gail.algo: sac`` — imitation wraps any SB3 algorithm's env with the learned
reward, so SAC stores the discriminator's reward *at collection time* in its replay buffer (the
rewards of old transitions go stale as the discriminator moves; imitation does not relabel).

The online env is nodeil.methods.policy_env.PolicyEnv (observation: the declared policy
observation, state + the skill's goal + skill one-hot, state and goal standardised by the split's
train demos; the goal in the action frame, a param; reset from the split's train demo seeds,
fixed horizon). Why the goal: every method gets the same inputs as NODE-IL's Control-NODE, (x, g).
Expert transitions come from the split's train demos, their actions mapped into the same action
frame. One generator per
split; the discriminator (imitation's BasicRewardNet on (obs, action), input-normalised) is
discarded after training.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from nodeil.config import option
from nodeil.data.demos import Demo
from nodeil.methods.base import Budget, FitResult, Method, method_dir
from nodeil.methods.bc import step_skills
from nodeil.methods.policy_env import (
    ActionFrame,
    PolicyEnv,
    observation_stats,
    observation_width,
    standardised_observation,
)
from nodeil.methods.regress import CheckpointError, goal_entry, load_checkpoint, recorded_goal, save_checkpoint
from nodeil.tasks.base import Task
from nodeil.train.loop import History, notify


@dataclass(frozen=True)
class GAILConfig:
    algo: Literal["ppo", "sac"] = option("ppo", "generator optimiser (imitation's main path: PPO; the paper: SAC)")
    total_timesteps: int = option(2048, "generator environment steps per split", lo=1)
    gen_train_timesteps: int = option(256, "generator steps per adversarial round (PPO: its rollout length n_steps)",
                                      lo=1)
    batch_size: int = option(64, "generator minibatch size", lo=1)
    learning_rate: float = option(3e-4, "generator learning rate", lo=0, lo_open=True)
    demo_batch_size: int = option(256, "expert transitions per discriminator update", lo=1)
    n_disc_updates_per_round: int = option(4, "discriminator updates per round", lo=1)
    max_episode_steps: int = option(100, "online episode length (fixed horizon: no early termination)", lo=1)
    action_frame: Literal["relative", "absolute"] = option("relative", "relative: a moves the TCP target from the "
                                                           "current TCP; absolute: a = u")
    pos_scale: float = option(0.07, "relative frame: metres of TCP offset per unit action "
                              "(demos' largest step: ~7 cm)", lo=0, lo_open=True)
    rot_scale: float = option(0.07, "relative frame: quaternion change per unit action", lo=0, lo_open=True)
    hidden: int = option(256, "hidden width of the policy / value / discriminator MLPs", lo=1)
    layers: int = option(2, "hidden layers of those MLPs", lo=1)
    workers: int = option(1, "processes fitting the splits side by side (one torch thread each; the generators do not "
                          "depend on it)", lo=1)


CHECKPOINT = "gail.pt"


def goal_relative(cfg: GAILConfig) -> bool:
    """The goal's frame in the observation: the generator's action frame."""
    return cfg.action_frame == "relative"


def observe(task: Task, x: np.ndarray, skill: int, relative: bool, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """x (D,) -> the env's observation (D + G + n_skills,) float32 (policy_env.standardised_observation)."""
    return standardised_observation(task, x[None], np.array([skill]), relative, mean, std)[0]


def expert_arrays(task: Task, demos: list[Demo], bounds, indices: list[int], frame: ActionFrame, relative: bool,
                  mean: np.ndarray, std: np.ndarray) -> dict[str, np.ndarray]:
    """obs, acts, next_obs, dones of the demos ``indices`` in the env's observation / action spaces."""
    obs: list[np.ndarray] = []
    nxt: list[np.ndarray] = []
    acts: list[np.ndarray] = []
    dones: list[bool] = []
    for i in indices:
        d = demos[i]
        T = len(d.actions)
        skills = step_skills(bounds[i], T)
        skills_next = np.append(skills[1:], skills[-1])
        obs.append(standardised_observation(task, d.states[:-1], skills, relative, mean, std))
        nxt.append(standardised_observation(task, d.states[1:], skills_next, relative, mean, std))
        acts.extend(frame.to_a(d.states[t], d.actions[t]).astype(np.float32) for t in range(T))
        dones.extend(t == T - 1 for t in range(T))
    return {"obs": np.concatenate(obs), "acts": np.stack(acts), "next_obs": np.concatenate(nxt),
            "dones": np.array(dones)}


def _frame(task: Task, cfg: GAILConfig) -> ActionFrame:
    return ActionFrame(task, cfg.action_frame, cfg.pos_scale, cfg.rot_scale)


def _make_algo(cfg: GAILConfig, venv: Any, seed: int) -> Any:
    from stable_baselines3 import PPO, SAC

    kwargs: dict[str, Any] = {"policy_kwargs": {"net_arch": [cfg.hidden] * cfg.layers},
              "learning_rate": cfg.learning_rate, "batch_size": cfg.batch_size, "seed": seed, "device": "cpu",
              "verbose": 0}
    if cfg.algo == "ppo":
        return PPO("MlpPolicy", venv, n_steps=cfg.gen_train_timesteps, **kwargs)
    return SAC("MlpPolicy", venv, learning_starts=min(cfg.gen_train_timesteps, cfg.total_timesteps // 2), **kwargs)


def _action_mse(policy: Any, val: dict[str, np.ndarray]) -> float:
    """Validation diagnostic: MSE between the deterministic generator action and the val demos' actions."""
    with torch.no_grad():
        a, _ = policy.predict(val["obs"], deterministic=True)
    return float(np.mean((np.clip(a, -1, 1) - val["acts"]) ** 2))


def fit_gail_split(task: Task, demos: list[Demo], bounds, split: dict, cfg: GAILConfig, seed: int,
                   settle_tol: float, threshold: float) -> tuple[dict[str, Any], History]:
    """Train one split's generator; returns (checkpoint entry, history)."""
    from imitation.algorithms.adversarial.gail import GAIL
    from imitation.data.types import Transitions
    from imitation.rewards.reward_nets import BasicRewardNet
    from imitation.util import logger as imit_logger
    from imitation.util.networks import RunningNorm
    from stable_baselines3.common.vec_env import DummyVecEnv

    torch.manual_seed(seed)
    frame, rel = _frame(task, cfg), goal_relative(cfg)
    mean, std = observation_stats(task, demos, bounds, split["train"], rel)
    exp = expert_arrays(task, demos, bounds, split["train"], frame, rel, mean, std)
    val = expert_arrays(task, demos, bounds, split["val"] or split["train"], frame, rel, mean, std)
    seeds = [demos[i].seed for i in split["train"]]
    venv = DummyVecEnv([lambda: PolicyEnv(task, seeds, cfg.max_episode_steps, mean, std, frame, settle_tol, threshold,
                                          seed, goal_relative=rel)])
    venv.seed(seed)
    hist = History()
    with tempfile.TemporaryDirectory(prefix="gail_log_") as logdir:
        algo = _make_algo(cfg, venv, seed)
        reward_net = BasicRewardNet(venv.observation_space, venv.action_space, normalize_input_layer=RunningNorm,
                                    hid_sizes=(cfg.hidden,) * cfg.layers)
        trainer = GAIL(demonstrations=Transitions(infos=np.array([{}] * len(exp["obs"])), **exp),
                       demo_batch_size=min(cfg.demo_batch_size, len(exp["obs"])), venv=venv, gen_algo=algo,
                       reward_net=reward_net, n_disc_updates_per_round=cfg.n_disc_updates_per_round,
                       gen_train_timesteps=cfg.gen_train_timesteps, log_dir=logdir,
                       custom_logger=imit_logger.configure(logdir, format_strs=[]))
        rounds = max(1, cfg.total_timesteps // cfg.gen_train_timesteps)
        # the body of imitation's AdversarialTrainer.train, unrolled to record each round's
        # discriminator loss (train() discards train_disc's stats)
        for r in range(rounds):
            trainer.train_gen(cfg.gen_train_timesteps)
            losses = []
            for _ in range(cfg.n_disc_updates_per_round):
                with _training(trainer.reward_train):
                    losses.append(float(trainer.train_disc()["disc_loss"]))
            hist.iteration.append((r + 1) * cfg.gen_train_timesteps)
            hist.train_loss.append(float(np.mean(losses)))
            hist.val_loss.append(_action_mse(algo.policy, val))
            hist.lr.append(cfg.learning_rate)
            notify(f"gail_split{split['split']}", hist.iteration[-1], hist.train_loss[-1], hist.val_loss[-1],
                   cfg.learning_rate)
        state = {k: v.detach().clone() for k, v in algo.policy.state_dict().items()}
    venv.close()
    # obs_mean / obs_std: (D + G,), the state's and the goal's; the state's (D,) std is also the
    # noise ablation's unit (GAILPolicy.state_std)
    entry = {"split": split["split"], "state_dict": state, "obs_mean": mean.tolist(), "obs_std": std.tolist()}
    return entry, hist


def _fit_split_job(task_name: str, goal: str, demos: list[Demo], bounds, split: dict, cfg: GAILConfig, seed: int,
                   settle_tol: float, threshold: float) -> tuple[dict[str, Any], History]:
    """``fit_gail_split`` as a JobPool job (the task by name, with its goal variant)."""
    from nodeil.tasks import get_task

    return fit_gail_split(get_task(task_name).with_goal(goal), demos, bounds, split, cfg, seed, settle_tol, threshold)


def _training(net: torch.nn.Module) -> Any:
    from imitation.util import networks

    return networks.training(net)


def fit_gail(task: Task, demos: list[Demo], bounds, splits, cfg: GAILConfig, seed: int, out: Path,
             settle_tol: float, threshold: float) -> tuple[History, dict[str, float]]:
    """Train a generator per split, ``cfg.workers`` splits side by side; write ``out`` (gail.pt) atomically.

    Each split is one job of its own seed on one torch thread (nodeil.pipeline.pool), so the generators
    are the same at any worker count. The returned history averages the splits' per-round
    discriminator loss (train) and validation action MSE (val)."""
    from nodeil.pipeline.pool import JobPool

    t0 = time.perf_counter()
    with JobPool(min(cfg.workers, len(splits))) as pool:
        jobs = [pool.submit(_fit_split_job, task.name, task.goal_variant, demos, bounds, s, cfg, seed + s["split"],
                            settle_tol, threshold) for s in splits]
        entries, hists = map(list, zip(*(job.result() for job in jobs)))
    hist = History(iteration=hists[0].iteration, lr=hists[0].lr,
                   train_loss=np.mean([h.train_loss for h in hists], 0).tolist(),
                   val_loss=np.mean([h.val_loss for h in hists], 0).tolist())
    seconds = time.perf_counter() - t0
    metrics = {"train_seconds": seconds, "final_disc_loss": hist.train_loss[-1],
               "final_val_action_mse": hist.val_loss[-1], "env_steps_per_split": float(hist.iteration[-1]),
               # generator steps per second of the whole fit (simulation, discriminator and SB3 updates,
               # gail.workers processes): what sets the budget a machine affords
               "env_steps_per_second": float(hist.iteration[-1]) * len(splits) / seconds}
    # the model's config, without how it was scheduled (workers): same generators, same checkpoint
    config = {k: v for k, v in dataclasses.asdict(cfg).items() if k != "workers"}
    save_checkpoint(out, "gail_policy", {"config": config, "task": task.name,
                                         "state_dim": task.state_dim, "n_skills": len(task.skills),
                                         "splits": [e["split"] for e in entries], "members": entries,
                                         **goal_entry(task)})
    return hist, metrics


def _policy_class(algo: str) -> Any:
    if algo == "ppo":
        from stable_baselines3.ppo.policies import MlpPolicy
    else:
        from stable_baselines3.sac.policies import MlpPolicy  # type: ignore[assignment]
    return MlpPolicy


class GAILPolicy:
    """The trained generator, deterministic (its mean action), as a nodeil Policy."""

    def __init__(self, task: Task, path: Path, split: int):
        import gymnasium as gym

        ck = load_checkpoint(path, "gail_policy", task.name, task.state_dim)
        task = recorded_goal(task, ck)  # the goal it was fit on (inputs.goal)
        if split not in ck["splits"]:
            raise ValueError(f"{path} holds splits {ck['splits']}, not split {split}; rerun its stage with "
                             "base.n_splits")
        cfg = GAILConfig(**ck["config"])
        entry = ck["members"][ck["splits"].index(split)]
        self.task, self.frame, self.relative = task, _frame(task, cfg), goal_relative(cfg)
        self.mean, self.std = np.asarray(entry["obs_mean"]), np.asarray(entry["obs_std"])
        n = observation_width(task)
        if len(self.mean) + len(task.skills) != n:
            # a checkpoint from before the goal was in the observation (state + skill one-hot)
            raise CheckpointError(f"checkpoint {path} was trained on observations of width "
                                  f"{len(self.mean) + len(task.skills)}, but task {task.name!r}'s (state + goal + "
                                  f"skill one-hot) is {n}; rerun its stage")
        obs_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)
        act_space = gym.spaces.Box(-1.0, 1.0, (8,), np.float32)
        self.policy = _policy_class(cfg.algo)(obs_space, act_space, lambda _: 0.0, net_arch=[cfg.hidden] * cfg.layers)
        try:
            self.policy.load_state_dict(entry["state_dict"])
        except RuntimeError as e:
            raise CheckpointError(f"checkpoint {path} does not match its stored config ({str(e).splitlines()[0]}); "
                                  f"rerun its stage") from e
        self.policy.set_training_mode(False)

    def act(self, x: np.ndarray, skill: int) -> np.ndarray:
        a, _ = self.policy.predict(observe(self.task, x, skill, self.relative, self.mean, self.std), deterministic=True)
        return self.frame.to_u(x, a)

    def plan(self, x: np.ndarray, skill: int) -> np.ndarray:
        return self.act(x, skill)[None]

    def state_std(self, skill: int) -> np.ndarray:
        """(D,) the split's train-state std (the observation's first D columns)."""
        return self.std[: self.task.state_dim].copy()


# ---- the registry record (nodeil.methods): artifacts are the directory artifacts/<task>/methods/gail/ ----
def _fit(task: Task, demos: list[Demo], bounds, splits, p: Any, seed: int, out: Path) -> FitResult:
    hist, metrics = fit_gail(task, demos, bounds, splits, p.gail, seed, out / CHECKPOINT, p.segment.gripper_settle_tol,
                             p.segment.distance_threshold)
    return FitResult({"gail": out}, metrics, hist)


def _load(artifacts: dict[str, Path], task: Task, split: int) -> GAILPolicy:
    return GAILPolicy(task, method_dir(artifacts, "gail") / CHECKPOINT, split)


def _whole_rounds(key: str, value: float, section: GAILConfig) -> int:
    """Generator steps in whole adversarial rounds of ``gen_train_timesteps`` (at least one)."""
    rounds = section.gen_train_timesteps
    return max(1, int(round(value / rounds))) * rounds


#: the skill tracker of its training rollouts reads the segment stage's rules
METHOD = Method("gail", "GAIL", _fit, _load, config=GAILConfig, column=20,
                reads=("inputs", "gail", "segment.gripper_settle_tol", "segment.distance_threshold"),
                history_title="train: discriminator loss, val: action MSE",
                budget=Budget(("total_timesteps",), "generator environment steps", "final_disc_loss", _whole_rounds))
