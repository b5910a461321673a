"""BCO(alpha): Behavioral Cloning from Observation (Torabi et al., 2018).

1. Pre-demonstration: the agent explores the simulator (pd_ee_pose) with random TCP-pose
   targets around its current TCP, from fresh reset seeds (disjoint from every demo seed, so
   never a test seed); the transitions (x_t, u_t, x_{t+1}) train an inverse dynamics model
   M(x_t, x_{t+1} - x_t) -> u_t.
2. The demonstrations' state-only trajectories are labelled with M's actions and BC is fit on
   them (nodeil.methods.bc, the same regression as the BC baseline, on the same inputs as
   NODE-IL's Control-NODE: x, the skill's goal g, the skill one-hot). M itself needs no goal:
   the action is read off the state change.
3. alpha post-demonstration iterations: each split's current policy (plus Gaussian noise on its
   TCP target) explores from that split's *train* demo seeds, its transitions join the
   exploration set, M is refit, the demos are relabelled and BC refit.

The demonstrated actions are never read: only ``Demo.states``. One inverse model and one policy
per split (ensemble members), as for BC.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nodeil.config import OptimConfig, option
from nodeil.data.demos import Demo
from nodeil.data.features import action_offset
from nodeil.methods.base import Budget, FitResult, Method, method_dir
from nodeil.methods.bc import GRIPPER, BCConfig, MLPPolicy, member_data, policy_payload
from nodeil.methods.policy_env import ActionFrame, PolicyEnv, observation_stats
from nodeil.methods.regress import EnsembleRegressor, MemberData, fit_regressor, save_checkpoint
from nodeil.tasks.base import Task
from nodeil.tasks.geometry import quat_mul
from nodeil.train.loop import History


@dataclass(frozen=True)
class BCOConfig:
    explore_steps: int = option(2000, "pre-demonstration exploration: simulator steps of random TCP-pose actions "
                                "(shared by all splits; fresh seeds)", lo=1)
    explore_episode_steps: int = option(50, "exploration episode length before the next reset", lo=1)
    explore_pos_noise: float = option(0.03, "exploration: TCP target offset from the current TCP, uniform per axis in "
                                      "+-this (m)", lo=0)
    explore_rot_noise: float = option(0.1, "exploration: TCP target rotation, uniform per axis in +-this (rad)", lo=0)
    explore_gripper_flip: float = option(0.05, "exploration: per-step probability that the gripper command flips", lo=0,
                                         hi=1)
    alpha: int = option(1, "BCO(alpha): post-demonstration iterations (policy explores, inverse model refit, demos "
                        "relabelled, BC refit)", lo=0)
    alpha_steps: int = option(300, "simulator steps per split per post-demonstration iteration (train demo seeds)",
                              lo=1)
    alpha_pos_noise: float = option(0.01, "post-demonstration exploration: Gaussian noise std on the policy's TCP "
                                    "target (m)", lo=0)
    inverse_hidden: int = option(256, "hidden width of the inverse dynamics MLP", lo=1)
    inverse_layers: int = option(3, "hidden layers of the inverse dynamics MLP", lo=1)
    inverse_optim: OptimConfig = field(default_factory=OptimConfig, metadata={"help": "inverse-model training"})
    policy: BCConfig = field(default_factory=BCConfig, metadata={"help": "the BC step on the inferred actions"})


CHECKPOINT = "bco.pt"
#: fresh exploration seeds start here: far above the demos' seed_base + attempt range
FRESH_SEED_BASE = 50_000_000


def fresh_seeds(n: int, seed: int, exclude: set[int]) -> list[int]:
    seeds = [FRESH_SEED_BASE + 10_000 * seed + i for i in range(n)]
    clash = exclude.intersection(seeds)
    if clash:
        raise ValueError(f"fresh exploration seeds {sorted(clash)[:5]} are demo seeds; change FRESH_SEED_BASE")
    return seeds


def _small_rotation(rv: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(rv))
    if angle < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * rv / angle])


def random_action(task: Task, x: np.ndarray, psi: float, cfg: BCOConfig, rng: np.random.Generator) -> np.ndarray:
    """A random TCP-pose target u (8,) around the current TCP of x; the gripper flag persists
    and flips with probability ``explore_gripper_flip`` (so both finger states get explored)."""
    tcp = x[task.part_slice("tcp_pose")]
    p = tcp[:3] + rng.uniform(-cfg.explore_pos_noise, cfg.explore_pos_noise, 3)
    q = quat_mul(tcp[3:7], _small_rotation(rng.uniform(-cfg.explore_rot_noise, cfg.explore_rot_noise, 3)))
    q = task._aligned("tcp_pose", q / np.linalg.norm(q))  # the demos' quaternion sign convention
    if rng.random() < cfg.explore_gripper_flip:
        psi = -psi
    return np.concatenate([task.normalize_pos(p), q, [psi]])


def explore(env: PolicyEnv, steps: int, episode_steps: int, choose, rng: np.random.Generator
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run ``choose(x, skill, psi_prev, rng) -> u`` for ``steps`` simulator steps; (x_t, u_t, x_{t+1}) arrays."""
    xs: list[np.ndarray] = []
    us: list[np.ndarray] = []
    xn: list[np.ndarray] = []
    while len(xs) < steps:
        env.reset(seed=int(rng.integers(2**31)))
        psi = 1.0
        for _ in range(min(episode_steps, steps - len(xs))):
            x = env.x.copy()
            u = choose(x, env.skill, psi, rng)
            psi = float(u[-1])
            xs.append(x)
            us.append(u)
            xn.append(env.step_u(u).copy())
    return np.stack(xs), np.stack(us), np.stack(xn)


def inverse_inputs(x: np.ndarray, x_next: np.ndarray) -> np.ndarray:
    """(n, D), (n, D) -> (n, 2D): the state and its change (the change is what reveals the action)."""
    return np.concatenate([x, x_next - x], axis=1)


def inverse_targets(task: Task, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The TCP target relative to the current TCP: the inverse model then learns a displacement
    map that transfers across the workspace rather than memorising absolute positions."""
    return u - action_offset(task, x, True)


def label_demos(task: Task, model: EnsembleRegressor, member: int, demos: list[Demo]) -> list[np.ndarray]:
    """Inferred actions (T, 8) for every demo from its states alone (gripper snapped to +-1)."""
    import torch

    E = model.mean_in.shape[0]
    out = []
    for d in demos:
        x, xn = d.states[:-1], d.states[1:]
        inp = torch.zeros(E, len(x), 2 * task.state_dim)
        inp[member] = torch.tensor(inverse_inputs(x, xn), dtype=torch.float32)
        with torch.no_grad():
            y = model.predict(inp)[member].double().numpy()
        u = y + action_offset(task, x, True)
        u[:, 3:7] /= np.maximum(np.linalg.norm(u[:, 3:7], axis=1, keepdims=True), 1e-9)
        u[:, -1] = np.where(u[:, -1] >= 0, 1.0, -1.0)
        out.append(u)
    return out


def _split_env(task: Task, demos: list[Demo], bounds, cfg: BCOConfig, seeds: list[int], steps: int,
               settle_tol: float, threshold: float, seed: int) -> PolicyEnv:
    """The exploration env. BCO reads its state x and skill, never its observation (the policy
    builds its own inputs from x), but the env still declares one: standardised by all demos' states."""
    relative = cfg.policy.action_frame == "relative"
    mean, std = observation_stats(task, demos, bounds, list(range(len(demos))), relative)
    return PolicyEnv(task, seeds, steps, mean, std, ActionFrame(task, "absolute", 1.0, 1.0), settle_tol, threshold,
                     seed, goal_relative=relative)


def fit_bco(task: Task, demos: list[Demo], bounds, splits, cfg: BCOConfig, seed: int, out: Path,
            settle_tol: float, threshold: float) -> tuple[History, dict[str, float]]:
    """Fit BCO(alpha) for every split; write ``out`` (bco.pt) atomically; return (history, metrics).

    The history is the final BC fit's; metrics include the inverse model's held-out error on
    the demonstrations' true actions (a diagnostic only: nothing is trained on them).
    """
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    demo_seeds = {d.seed for d in demos}
    seeds = fresh_seeds(max(1, cfg.explore_steps // cfg.explore_episode_steps + 1), seed, demo_seeds)
    env = _split_env(task, demos, bounds, cfg, seeds, cfg.explore_episode_steps, settle_tol, threshold, seed)
    try:
        x, u, xn = explore(env, cfg.explore_steps, cfg.explore_episode_steps,
                           lambda x, k, psi, r: random_action(task, x, psi, cfg, r), rng)
    finally:
        env.close()
    explore_s = time.perf_counter() - t0
    # per split: its own growing exploration set (all start from the shared pre-demo one)
    data = [[(x, u, xn)] for _ in splits]
    metrics: dict[str, float] = {"explore_steps": float(len(x))}
    model, hist = None, History()
    for it in range(cfg.alpha + 1):
        inv_train, inv_val = [], []
        for parts in data:
            X, U, XN = (np.concatenate(a) for a in zip(*parts))
            perm = np.random.default_rng(seed + it).permutation(len(X))
            n_val = max(1, len(X) // 10)
            tr, va = perm[n_val:], perm[:n_val]
            inv_train.append(MemberData(inverse_inputs(X[tr], XN[tr]), inverse_targets(task, X[tr], U[tr])))
            inv_val.append(MemberData(inverse_inputs(X[va], XN[va]), inverse_targets(task, X[va], U[va])))
        inverse, _ = fit_regressor(f"bco_inverse{it}", inv_train, inv_val, cfg.inverse_hidden, cfg.inverse_layers,
                                   cfg.inverse_optim, seed + it, GRIPPER)
        labels = [label_demos(task, inverse, e, demos) for e in range(len(splits))]
        if it == 0:
            metrics.update(_label_errors(task, demos, splits, labels))
        # fit_policy takes one label list: members differ in labels, so fit per split and merge
        model, hist = _fit_per_split_labels(task, demos, bounds, splits, cfg, seed, labels)
        if it == cfg.alpha:
            break
        t1 = time.perf_counter()
        for e, s in enumerate(splits):
            data[e].append(_policy_explore(task, demos, bounds, splits, cfg, model, e, s, seed + 100 * (it + 1) + e,
                                           settle_tol, threshold))
        explore_s += time.perf_counter() - t1
    assert model is not None
    metrics.update(_label_errors(task, demos, splits, labels, prefix="final_"))
    metrics["explore_seconds"] = explore_s
    # simulator steps per second while exploring (pre- and post-demonstration): the budget's price
    metrics["env_steps_per_second"] = (cfg.explore_steps + cfg.alpha * cfg.alpha_steps * len(splits)) / explore_s
    metrics["train_seconds"] = time.perf_counter() - t0
    metrics["val_loss_best"] = float(min(hist.val_loss))
    save_checkpoint(out, "bco_policy", {**policy_payload(task, model, cfg.policy, demos, splits), "alpha": cfg.alpha})
    return hist, metrics


def _fit_per_split_labels(task: Task, demos: list[Demo], bounds, splits, cfg: BCOConfig, seed: int,
                          labels: list[list[np.ndarray]]) -> tuple[EnsembleRegressor, History]:
    """BC with member e trained on split e's labels: one batched fit whose members see their own data."""
    hidden, rel = cfg.policy.hidden_state_parts, cfg.policy.action_frame == "relative"
    train = [member_data(task, demos, bounds, s["train"], hidden, rel, labels[e], cfg.policy.switch_oversample)
             for e, s in enumerate(splits)]
    val = [member_data(task, demos, bounds, s["val"] or s["train"], hidden, rel, labels[e])
           for e, s in enumerate(splits)]
    return fit_regressor("bco_policy", train, val, cfg.policy.hidden, cfg.policy.layers, cfg.policy.optim, seed,
                         GRIPPER, cfg.policy.input_noise)


class _MemberPolicy(MLPPolicy):
    """An in-memory MLPPolicy view of one member of a freshly fitted ensemble (no checkpoint)."""

    def __init__(self, task: Task, model: EnsembleRegressor, member: int, hidden_parts: list[str], relative: bool):
        self.task, self.model, self.member, self.relative = task, model, member, relative
        self.hidden_parts = list(hidden_parts)


def _policy_explore(task: Task, demos: list[Demo], bounds, splits, cfg: BCOConfig, model: EnsembleRegressor,
                    member: int, split: dict, seed: int, settle_tol: float, threshold: float):
    policy = _MemberPolicy(task, model, member, cfg.policy.hidden_state_parts, cfg.policy.action_frame == "relative")
    ws_h = (task.workspace_high - task.workspace_low) / 2
    train_seeds = [demos[i].seed for i in split["train"]]
    horizon = max(len(demos[i].actions) for i in split["train"])
    env = _split_env(task, demos, bounds, cfg, train_seeds, horizon, settle_tol, threshold, seed)

    def choose(x, skill, psi, rng):
        u = policy.act(x, skill)
        u[:3] += rng.normal(0.0, cfg.alpha_pos_noise, 3) / ws_h
        return u

    try:
        return explore(env, cfg.alpha_steps, horizon, choose, np.random.default_rng(seed))
    finally:
        env.close()


def _label_errors(task: Task, demos: list[Demo], splits, labels: list[list[np.ndarray]], prefix: str = ""
                  ) -> dict[str, float]:
    """Mean TCP-target error (mm) and gripper-flag agreement of the inferred labels on each split's
    train demos, against the demos' true actions (diagnostic)."""
    pos_mm, grip = [], []
    for e, s in enumerate(splits):
        for i in s["train"]:
            true, lab = demos[i].actions, labels[e][i]
            pos_mm.append(np.linalg.norm(task.denormalize_pos(lab[:, :3]) - task.denormalize_pos(true[:, :3]), axis=1)
                          * 1000)
            grip.append(np.sign(lab[:, -1]) == np.sign(true[:, -1]))
    return {f"{prefix}label_pos_error_mm": float(np.concatenate(pos_mm).mean()),
            f"{prefix}label_gripper_agreement": float(np.concatenate(grip).mean())}


def load_bco_policy(task: Task, path: Path, split: int) -> MLPPolicy:
    return MLPPolicy(task, path, split, kind="bco_policy")



# ---- the registry record (nodeil.methods): artifacts are the directory artifacts/<task>/methods/bco/ ----
def _fit(task: Task, demos: list[Demo], bounds, splits, p: Any, seed: int, out: Path) -> FitResult:
    hist, metrics = fit_bco(task, demos, bounds, splits, p.bco, seed, out / CHECKPOINT, p.segment.gripper_settle_tol,
                            p.segment.distance_threshold)
    return FitResult({"bco": out}, metrics, hist)


def _load(artifacts: dict[str, Path], task: Task, split: int) -> MLPPolicy:
    return load_bco_policy(task, method_dir(artifacts, "bco") / CHECKPOINT, split)


#: the skill tracker of its exploration rollouts reads the segment stage's rules
METHOD = Method("bco", "BCO", _fit, _load, config=BCOConfig, column=30,
                reads=("inputs", "bco", "segment.gripper_settle_tol", "segment.distance_threshold"),
                budget=Budget(("explore_steps", "alpha_steps"), "exploration environment steps", "val_loss_best"))
