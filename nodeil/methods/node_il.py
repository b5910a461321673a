"""NODE-IL: fit Dynamic-NODEs, fit Control-NODEs through them, and the MPC policy.

One ensemble member per (split, skill); the ensemble is trained as one model (see
nodeil.models.ode). Artifacts are single ``.pt`` files holding weights, feature statistics,
the config and the member list, validated on load. Its params are two sections, ``dynamics``
(``DynamicsConfig``) and ``control`` (``ControlConfig``), and its record (``METHOD``, at the end)
lists its two fit steps, each a dvc stage of its own: Dynamic-NODE, then Control-NODE through it.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np
import torch

from nodeil.config import OptimConfig, SolverConfig, option, with_task_entries
from nodeil.data.demos import Demo
from nodeil.data.features import EnsembleFeatures, MemberStats
from nodeil.data.windows import Windows, member_windows, stack_members
from nodeil.methods.base import FitResult, FitStep, Method, StepInputs
from nodeil.models.nodes import ControlNODE, DynamicNODE
from nodeil.pipeline.io import atomic_path, load_torch
from nodeil.tasks.base import ACTION_DIM, Task
from nodeil.train.loop import History, fit


@dataclass(frozen=True)
class DynamicsConfig:
    """NODE-IL's Dynamic-NODE (params section ``dynamics``)."""

    hidden: int = option(320, "hidden width of f_dyn (Table I: 320)", lo=1)
    layers: int = option(3, "hidden layers (Table I: 3)", lo=1)
    augment_dim: int = option(8, "ANODE zero augmentation", lo=0)
    rollout_horizon: int = option(1, "steps of the multi-step rollout loss (1 = the paper's one-step MSE)", lo=1)
    solver: SolverConfig = field(default_factory=SolverConfig, metadata={"help": "ODE solver"})
    optim: OptimConfig = field(default_factory=OptimConfig, metadata={"help": "training"})


@dataclass(frozen=True)
class ControlConfig:
    """NODE-IL's Control-NODE (params section ``control``; GP-IL trains the same one through its GP)."""

    hidden: int = option(640, "hidden width of f_ctrl (Table I: 640)", lo=1)
    layers: int = option(3, "hidden layers (Table I: 3)", lo=1)
    augment_dim: int = option(8, "ANODE zero augmentation", lo=0)
    horizon: int = option(10, "N, actions predicted per plan", lo=1)
    alpha: float = option(500.0, "weight of the state-sequence MSE (paper: 500)", lo=0)
    beta: float = option(100.0, "weight of the terminal-state MSE (paper: 100)", lo=0)
    first_state_weight: float = option(0.0, "extra weight on x_1 (the state the MPC's applied action reaches); "
                                       "0 = paper", lo=0)
    hidden_state_parts: list[str] = option([], "state parts the Control-NODE does not see (fed as their training "
                                           "mean); the Dynamic-NODE still rolls out the full state. [] = paper")
    input_noise: float = option(0.0, "std of Gaussian noise added to the planning state x_0 during training "
                                "(standardised units; targets unchanged); 0 = paper", lo=0)
    action_weight: float = option(0.0, "weight of an MSE between the plan's pose targets and the demonstrated ones "
                                  "(standardised); 0 = paper", lo=0)
    action_weight_per_task: dict[str, float] = option({}, "action_weight for the named tasks instead of the common "
                                                      "one (chosen on validation demos); {} = the common one "
                                                      "everywhere", lo=0, hi_open=True)
    iterations_per_task: dict[str, int] = option({}, "optim.iterations for the named tasks instead of the common one "
                                                 "(chosen on validation demos); {} = the common one everywhere",
                                                 lo=1, hi_open=True)
    gripper_weight: float = option(0.0, "weight of an MSE on the predicted gripper command psi against the demos' "
                                   "(0 = paper: states only)", lo=0)
    switch_oversample: int = option(1, "repeat each training window whose first gripper command switches (the "
                                    "demo's one-step open / close) this many times (1 = paper)", lo=1)
    switch_oversample_per_task: dict[str, int] = option({}, "switch_oversample for the named tasks instead of the "
                                                        "common one (chosen on validation demos); {} = the common "
                                                        "one everywhere", lo=1, hi_open=True)
    action_frame: Literal["relative", "absolute"] = option("relative", "relative: TCP targets as offsets from the "
                                                           "planning state's TCP, goal relative to the TCP")
    #: a copy of inputs.goal (every method's goal variant), kept in this config because the
    #: Control-NODE's checkpoint stores its config whole and its loader plans with that goal
    goal: Literal["derived", "paper"] = option("derived", "the skill goal g the Control-NODE is conditioned on",
                                               follows="inputs.goal")
    action_weight_schedule: Literal["constant", "linear"] = option("constant", "action_weight over training: "
                                                                   "constant, or linear from action_weight at the "
                                                                   "first iteration to 0 at the last (the "
                                                                   "Dynamic-NODE alone shapes the final plans)")
    solver: SolverConfig = field(default_factory=SolverConfig, metadata={"help": "ODE solver"})
    optim: OptimConfig = field(default_factory=OptimConfig, metadata={"help": "training"})

    def for_task(self, task_name: str) -> ControlConfig:
        """This config with the task's own entries (action_weight_per_task, switch_oversample_per_task,
        iterations_per_task) applied."""
        return with_task_entries(self, task_name, {"action_weight_per_task": "action_weight",
                                                   "switch_oversample_per_task": "switch_oversample",
                                                   "iterations_per_task": "optim.iterations"})


class CheckpointError(ValueError):
    pass


def members_of(n_splits: int, n_skills: int) -> list[tuple[int, int]]:
    return [(s, k) for s in range(n_splits) for k in range(n_skills)]


def _windows(demos, bounds, splits, members, horizon, pad, part, switch_oversample: int = 1):
    return stack_members([member_windows(demos, bounds, splits[s][part] or splits[s]["train"], k, horizon, pad,
                                         switch_oversample) for s, k in members])


def _checkpoint_meta(cfg: Any, members: list[tuple[int, int]], stats: list[MemberStats], relative: bool, task: Task,
                     **extra: Any) -> dict[str, Any]:
    """What a checkpoint stores beside its weights (in this key order)."""
    return {"config": dataclasses.asdict(cfg), "members": members, "stats": [s.to_dict() for s in stats],
            "relative": relative, "task": task.name, "state_dim": task.state_dim, **extra}


def save_checkpoint(path: Path, kind: str, model: torch.nn.Module, meta: dict[str, Any]) -> None:
    with atomic_path(path) as tmp:
        torch.save({"kind": kind, "state_dict": model.state_dict(), **meta}, tmp)


def load_checkpoint(path: Path, kind: str) -> dict[str, Any]:
    if not Path(path).exists():
        raise CheckpointError(f"checkpoint {path} is missing: run the stage that writes it (dvc repro)")
    try:
        ck = load_torch(path)
    except Exception as e:
        raise CheckpointError(f"checkpoint {path} is unreadable ({type(e).__name__}: {e}); delete it and rerun its "
                              "stage") from e
    if not isinstance(ck, dict) or ck.get("kind") != kind:
        raise CheckpointError(f"checkpoint {path} holds {ck.get('kind') if isinstance(ck, dict) else type(ck)!r}, "
                              f"expected {kind!r}")
    return ck


def _restore(model: torch.nn.Module, ck: dict, path: Path) -> None:
    try:
        model.load_state_dict(ck["state_dict"])
    except RuntimeError as e:
        raise CheckpointError(f"checkpoint {path} does not match its model config ({e.__class__.__name__}: "
                              f"{str(e).splitlines()[0]}); rerun the stage that wrote it") from e


def build_dynamics(task: Task, n_members: int, cfg: DynamicsConfig) -> DynamicNODE:
    return DynamicNODE(n_members, task.state_dim, ACTION_DIM, cfg.hidden, cfg.layers, cfg.augment_dim, cfg.solver)


def build_control(task: Task, n_members: int, cfg: ControlConfig) -> ControlNODE:
    return ControlNODE(n_members, task.state_dim, task.goal_dim, ACTION_DIM, cfg.horizon, cfg.hidden, cfg.layers,
                       cfg.augment_dim, cfg.solver)


def fit_fingerprint(cfg: Any, relative: bool, seed: int, demos: list[Demo], bounds, splits, *models: Any) -> str:
    """What a resumed fit must have been trained on: its config, frame and seed, every demo's states
    and actions with its skill bounds, the splits, and the files (or loaders) of the models it
    trains through. A fit interrupted, then rerun after an edit of base.seed, segment.* or the
    demos, starts afresh instead of resuming weights trained on the old data."""
    import hashlib

    h = hashlib.sha256(f"{cfg!r}|{relative}|{seed}|{bounds!r}|{splits!r}".encode())
    for d in demos:
        h.update(f"{d.seed}".encode())
        h.update(np.ascontiguousarray(d.states).tobytes())
        h.update(np.ascontiguousarray(d.actions).tobytes())
    for m in models:
        path = Path(m) if isinstance(m, (str, Path)) else None
        files = [] if path is None else [path] if path.is_file() else sorted(f for f in path.rglob("*") if f.is_file())
        for f in files:
            h.update(f.read_bytes())
        if not files:  # None (no dynamics), or a loader: named, never by its id() (it differs per process)
            h.update((f"{m.__module__}.{m.__qualname__}" if callable(m) else repr(m)).encode())
    return h.hexdigest()


# --------------------------------------------------------------------------------------------- dynamics
def fit_dynamics(task: Task, demos: list[Demo], bounds, splits, cfg: DynamicsConfig, relative: bool, seed: int,
                 out: Path, resume_ckpt: Path | None = None) -> tuple[History, dict[str, float]]:
    """Fit the Dynamic-NODE ensemble (a member per (split, skill)) to the H-step open-loop rollouts of its
    train demos' windows, each member's best weights chosen on its validation windows; writes ``out``."""
    torch.manual_seed(seed)
    members = members_of(len(splits), len(task.skills))
    feat = EnsembleFeatures.from_demos(task, demos, bounds, splits, members, relative)
    model = build_dynamics(task, len(members), cfg)
    train = _windows(demos, bounds, splits, members, cfg.rollout_horizon, "mask", "train")
    val = _windows(demos, bounds, splits, members, cfg.rollout_horizon, "mask", "val")
    val_batch = val.subset(256, torch.Generator().manual_seed(seed + 1))
    loss = functools.partial(dynamics_loss, model, feat)
    t0 = time.perf_counter()
    hist = fit("dynamics", model, lambda g: loss(*train.sample(cfg.optim.batch_size, g)), lambda: loss(*val_batch),
               cfg.optim, seed, resume_ckpt, fingerprint=fit_fingerprint(cfg, relative, seed, demos, bounds, splits))
    train_s = time.perf_counter() - t0
    metrics = {**dynamics_errors(model, feat, val_batch, task), "train_seconds": train_s}
    save_checkpoint(out, "dynamic_node", model, _checkpoint_meta(cfg, members, feat.stats, relative, task))
    return hist, metrics


def dynamics_loss(model: DynamicNODE, feat: EnsembleFeatures, x: torch.Tensor, u: torch.Tensor, m: torch.Tensor
                  ) -> torch.Tensor:
    """Windows x (E, B, H+1, D), u (E, B, H, 8), mask m (E, B, H) in raw units -> (E,): each member's
    masked mean squared error of the H-step open-loop rollout, in state features."""
    xf, uf = feat.state(x), feat.action(u)
    pred = model.rollout(xf[:, :, 0], uf)
    err = (pred - xf[:, :, 1:]).pow(2).mean(-1) * m
    return err.sum((1, 2)) / m.sum((1, 2)).clamp_min(1)


@torch.no_grad()
def dynamics_errors(model: DynamicNODE, feat: EnsembleFeatures, batch, task: Task) -> dict[str, float]:
    """Held-out one-step and H-step open-loop errors: feature MSE and TCP position error (mm)."""
    x, u, m = batch
    xf, uf = feat.state(x), feat.action(u)
    pred = model.rollout(xf[:, :, 0], uf)
    raw = feat.state_inv(pred)
    tcp = task.part_slice("tcp_pose")
    tcp_err = (raw[..., tcp][..., :3] - x[:, :, 1:][..., tcp][..., :3]).norm(dim=-1) * 1000 * m
    mse = (pred - xf[:, :, 1:]).pow(2).mean(-1) * m
    H = pred.shape[2]
    return {
        "val_one_step_mse": float(mse[:, :, 0].sum() / m[:, :, 0].sum()),
        "val_multi_step_mse": float(mse.sum() / m.sum()),
        "val_one_step_tcp_mm": float(tcp_err[:, :, 0].sum() / m[:, :, 0].sum()),
        f"val_{H}_step_tcp_mm": float(tcp_err[:, :, -1].sum() / m[:, :, -1].sum().clamp_min(1)),
    }


def load_dynamics(path: Path, task: Task, members: list[tuple[int, int]] | None = None
                  ) -> tuple[DynamicNODE, EnsembleFeatures, dict]:
    """Load the ensemble, or only the given (split, skill) members of it."""
    ck = load_checkpoint(path, "dynamic_node")
    if ck.get("task") != task.name or ck.get("state_dim") != task.state_dim:
        raise CheckpointError(f"checkpoint {path} is for task {ck.get('task')!r} with state_dim "
                              f"{ck.get('state_dim')}, not {task.name!r} ({task.state_dim})")
    cfg = ck["config"]
    solver = SolverConfig(**cfg["solver"])
    stored = [tuple(m) for m in ck["members"]]
    model = DynamicNODE(len(stored), task.state_dim, ACTION_DIM, cfg["hidden"], cfg["layers"], cfg["augment_dim"],
                        solver)
    _restore(model, ck, path)
    stats = [MemberStats.from_dict(d) for d in ck["stats"]]
    if members is not None and list(members) != stored:
        missing = [m for m in members if m not in stored]
        if missing:
            raise CheckpointError(f"{path} has no Dynamic-NODE for (split, skill) {missing}; rerun the dynamics stage")
        idx = [stored.index(m) for m in members]
        model, stats = model.select(idx), [stats[i] for i in idx]
        ck = {**ck, "members": list(members)}
    return model, EnsembleFeatures(task, stats, ck["relative"]), ck


# --------------------------------------------------------------------------------------------- control
class DynamicsModel(Protocol):
    """What a Control-NODE trains through (Dynamic-NODE here, the GP in nodeil.methods.gp_il).

    rollout: standardised state features x0 (E, B, D) and action features (E, B, H, U) ->
    predicted state features x_1..x_H (E, B, H, D), differentiable in the actions.
    """

    def rollout(self, x0: torch.Tensor, actions: torch.Tensor) -> torch.Tensor: ...


#: (checkpoint path, task, members) -> (model, the features it was trained on, checkpoint dict)
DynamicsLoader = Callable[[Path, Task, list[tuple[int, int]]], tuple[DynamicsModel, EnsembleFeatures, dict]]


def fit_control(task: Task, demos: list[Demo], bounds, splits, cfg: ControlConfig, dynamics_path: Path | None,
                seed: int, out: Path, resume_ckpt: Path | None = None,
                dynamics_loader: DynamicsLoader | None = None) -> tuple[History, dict[str, float]]:
    """Train Control-NODEs through the frozen Dynamic-NODE ensemble (or, with dynamics_path=None,
    the "w/o Dynamic-NODE" ablation: supervised on the demonstrated action sequences).

    ``dynamics_loader`` swaps in another dynamics model (default: load_dynamics, Dynamic-NODE).
    """
    torch.manual_seed(seed)
    cfg = cfg.for_task(task.name)
    task = task.with_goal(cfg.goal)
    relative = cfg.action_frame == "relative"
    members = members_of(len(splits), len(task.skills))
    # control-output statistics span the planning horizon; the rest equals what the dynamics saw
    feat = EnsembleFeatures.from_demos(task, demos, bounds, splits, members, relative, cfg.horizon)
    dyn = None if dynamics_path is None else _frozen_dynamics(dynamics_path, task, members, feat, dynamics_loader)
    model = build_control(task, len(members), cfg)
    # oversampled in training only: validation and the first-action errors weigh every window once
    train = _windows(demos, bounds, splits, members, cfg.horizon, "hold", "train", cfg.switch_oversample)
    val = _windows(demos, bounds, splits, members, cfg.horizon, "hold", "val")
    val_batch = val.subset(128, torch.Generator().manual_seed(seed + 1))
    loss = ControlLoss(task, cfg, members, feat, model, dyn)
    t0 = time.perf_counter()
    hist = fit("control" if dyn is not None else "control_wo_dyn", model,
               lambda g: loss.on_train(train, g), lambda: loss.on_val(val_batch), cfg.optim, seed, resume_ckpt,
               fingerprint=fit_fingerprint(cfg, relative, seed, demos, bounds, splits, dynamics_path, dynamics_loader),
               frozen=(dyn,) if isinstance(dyn, torch.nn.Module) else (), on_iteration=loss.schedule)
    metrics = {"train_seconds": time.perf_counter() - t0,
               "val_loss_best": float(hist.val_loss and min(hist.val_loss) or 0),
               **first_action_errors(loss, val_batch, {"train": train, "val": val}, seed)}
    # the stats as the features' float32 buffers hold them: what control checkpoints have always stored
    save_checkpoint(out, "control_node", model, _checkpoint_meta(
        cfg, members, feat.to_stats(), relative, task, with_dynamics=dyn is not None, input_mask=loss.mask.tolist()))
    return hist, metrics


def _frozen_dynamics(path: Path, task: Task, members: list[tuple[int, int]], feat: EnsembleFeatures,
                     loader: DynamicsLoader | None) -> DynamicsModel:
    """The dynamics model at ``path`` (members ``members``), its weights frozen; refused unless it was
    trained on the states, actions and action frame that ``feat`` was fitted on."""
    dyn, dfeat, dck = (loader or load_dynamics)(path, task, members)
    if dck["relative"] != feat.relative or not (torch.allclose(dfeat.mean_x, feat.mean_x)
                                                and torch.allclose(dfeat.std_u, feat.std_u)):
        raise CheckpointError(f"{path} was trained on other demos, splits or action frame than this "
                              f"control stage; rerun the dynamics stage")
    if isinstance(dyn, torch.nn.Module):
        for p in dyn.parameters():
            p.requires_grad_(False)
    return dyn


def action_weight_at(cfg: ControlConfig, it: int) -> float:
    """The action anchor's weight at training iteration ``it`` (0-based): constant, or linear from
    action_weight at the first iteration to 0 after the last."""
    if cfg.action_weight_schedule == "constant":
        return cfg.action_weight
    return cfg.action_weight * (1.0 - it / cfg.optim.iterations)


class ControlLoss:
    """The Control-NODE's per-member loss (E,) on windows x (E, B, N+1, D), u (E, B, N, 8) in raw units:
    through the dynamics model ``dyn`` (state error of the planned rollout, plus the action anchor),
    or without one (action error against the demonstrated plan); the gripper term in both.
    Also the plan's first action, which the fit's metrics measure."""

    def __init__(self, task: Task, cfg: ControlConfig, members: list[tuple[int, int]], feat: EnsembleFeatures,
                 model: ControlNODE, dyn: DynamicsModel | None):
        self.task, self.cfg, self.members, self.feat, self.model, self.dyn = task, cfg, members, feat, model, dyn
        self.mask = input_mask(task, cfg.hidden_state_parts)
        self.skills = [k for _, k in members]
        self.anchor_weight = cfg.action_weight  # the training batch's (action_weight_schedule)

    def schedule(self, it: int) -> None:
        self.anchor_weight = action_weight_at(self.cfg, it)

    def on_train(self, windows: Windows, gen: torch.Generator) -> torch.Tensor:
        x, u, _ = windows.sample(self.cfg.optim.batch_size, gen)
        return self(x, u, gen, self.anchor_weight)

    def on_val(self, batch: tuple[torch.Tensor, ...]) -> torch.Tensor:
        # the anchor at its final weight: checkpoints of an annealed fit are compared on the objective
        # the schedule ends at, not on a weight that shrinks with the iteration (it would always pick the last)
        x, u, _ = batch
        return self(x, u, None, action_weight_at(self.cfg, self.cfg.optim.iterations))

    def goals(self, x0: torch.Tensor) -> torch.Tensor:
        """Planning states x0 (E, B, D) -> each member's skill goals (E, B, G)."""
        return torch.stack([self.task.goal(x0[e], self.skills[e]) for e in range(x0.shape[0])])

    def first_action(self, x0: torch.Tensor) -> torch.Tensor:
        """Planning states x0 (E, B, D) -> the plan's first raw action (E, B, 8)."""
        feat = self.feat
        return feat.control_to_action(self.model(feat.state(x0) * self.mask, feat.goal(self.goals(x0), x0), steps=1),
                                      x0)[:, :, 0]

    def __call__(self, x: torch.Tensor, u: torch.Tensor, gen: torch.Generator | None, anchor_weight: float
                 ) -> torch.Tensor:
        cfg, feat = self.cfg, self.feat
        x0 = x[:, :, 0]
        xf0 = feat.state(x0)
        if gen is not None and cfg.input_noise > 0:
            # perturbed planning states, unperturbed targets: the plan must lead back onto the
            # demonstration, which is what closed loop needs once the rollout drifts off it
            xf0 = xf0 + cfg.input_noise * torch.randn(xf0.shape, generator=gen)
        cf = self.model(xf0 * self.mask, feat.goal(self.goals(x0), x0))
        target = feat.action_to_control(u, x0)
        if self.dyn is None:  # w/o Dynamic-NODE: match the demonstrated actions directly
            err = (cf - target).pow(2).mean(-1)
        else:
            pred = self.dyn.rollout(xf0, feat.action(feat.control_to_action(cf, x0)))
            err = (pred - feat.state(x[:, :, 1:])).pow(2).mean(-1)
        loss = cfg.alpha * err.mean(2) + cfg.beta * err[:, :, -1] + cfg.first_state_weight * err[:, :, 0]
        if cfg.action_weight and self.dyn is not None:
            # anchors the plan to the demonstrated targets where the learned dynamics is
            # insensitive to the action (the TCP velocity alone predicts the next pose well)
            loss = loss + anchor_weight * (cf[..., :-1] - target[..., :-1]).pow(2).mean((2, 3))
        if cfg.gripper_weight:
            # psi is a discrete command whose effect on the state (finger opening) shows up late and
            # weakly: states alone never taught the reach skill to close the gripper (measured)
            loss = loss + cfg.gripper_weight * (cf[..., -1] - target[..., -1]).pow(2).mean(2)
        return loss.mean(1)


@torch.no_grad()
def first_action_errors(loss: ControlLoss, val_batch: tuple[torch.Tensor, ...], windows: dict[str, Windows],
                        seed: int) -> dict[str, float]:
    """Action errors of the plan's first step (raw units, never on the test split: no fit reads it).

    val_first_action_pos_mm: mean TCP-target distance (mm) on the validation batch. Then per skill, on
    train and validation windows: the mean distance (mm) between the plan's first TCP target and the
    demonstrated one, beside the "hold still" baseline (target = the current TCP). A skill whose error
    is not well below holding still has not learnt to move (issue 11)."""
    task, members = loss.task, loss.members
    x, u, _ = val_batch
    uhat = loss.first_action(x[:, :, 0])
    pos = task.workspace_high - task.workspace_low
    out = {"val_first_action_pos_mm": float(((uhat[..., :3] - u[:, :, 0, :3])
                                             * torch.tensor(pos / 2)).norm(dim=-1).mean() * 1000)}
    half = torch.tensor((task.workspace_high - task.workspace_low) / 2)
    tcp = task.part_slice("tcp_pose")
    for part, w in windows.items():
        x, u, _ = w.subset(256, torch.Generator().manual_seed(seed + 2))
        x0 = x[:, :, 0]
        uhat = loss.first_action(x0)
        err = ((uhat[..., :3] - u[:, :, 0, :3]) * half).norm(dim=-1).mean(1) * 1000  # (E,)
        demo_p = task.denormalize_pos(u[:, :, 0, :3].double().numpy())
        hold = torch.tensor(np.linalg.norm(demo_p - x0[..., tcp][..., :3].double().numpy(), axis=-1).mean(1) * 1000)
        for k, name in enumerate(task.skills):
            sel = [e for e, (_, kk) in enumerate(members) if kk == k]
            out[f"first_action_mm_{part}_{name}"] = float(err[sel].mean())
            out[f"hold_still_mm_{part}_{name}"] = float(hold[sel].mean())
    return out


def input_mask(task: Task, hidden_parts: list[str]) -> torch.Tensor:
    """(D,) 1/0 mask over the standardised state: 0 = the Control-NODE sees the part's training mean.

    Why hide anything: with the TCP velocity in its input, a policy fitted to smooth expert motion
    learns "keep moving the way you move" (target ~ pose + velocity) and ignores the goal; in
    closed loop that feeds back on itself and drifts away (measured: causal confusion).
    """
    m = torch.ones(task.state_dim)
    for name in hidden_parts:
        m[task.part_slice(name)] = 0.0
    return m


class NodeILPolicy:
    """MPC with Control-NODE: at every step plan from the observed state, apply only u_0.

    Solves the control ODE only up to the first action (steps=1): identical u_0 to solving the
    full horizon for fixed-step solvers, at 1/N of the cost.
    """

    def __init__(self, task: Task, control_path: Path, split: int):
        ck = load_checkpoint(control_path, "control_node")
        cfg = ck["config"]
        members = [tuple(m) for m in ck["members"]]
        task = task.with_goal(cfg.get("goal", "derived"))  # checkpoints older than control.goal: derived
        self.task = task
        self.index = {k: members.index((split, k)) for k in range(len(task.skills))}
        solver = SolverConfig(**cfg["solver"])
        ccfg = ControlConfig(**{**cfg, "solver": solver, "optim": ControlConfig().optim})
        self.model = build_control(task, len(members), ccfg)
        _restore(self.model, ck, control_path)
        self.model.eval()
        self.feat = EnsembleFeatures(task, [MemberStats.from_dict(d) for d in ck["stats"]], ck["relative"])
        self.with_dynamics = ck["with_dynamics"]
        self.mask = torch.tensor(ck.get("input_mask", [1.0] * task.state_dim), dtype=torch.float32)
        self._single: dict[int, tuple[ControlNODE, EnsembleFeatures]] = {}

    def _member(self, skill: int) -> tuple[ControlNODE, EnsembleFeatures]:
        """A one-member view (weights copied) so batch-1 MPC does not pay for the whole ensemble."""
        if skill not in self._single:
            e = self.index[skill]
            self._single[skill] = (self.model.member(e), self.feat.member(e))
        return self._single[skill]

    @torch.no_grad()
    def plan(self, x: np.ndarray, skill: int, steps: int | None = None) -> np.ndarray:
        """x (D,) observed state -> the plan u_0..u_{steps-1} (steps, 8) of raw TCP-pose actions."""
        model, feat = self._member(skill)
        xt = torch.tensor(x, dtype=torch.float32).reshape(1, 1, -1)
        g = self.task.goal(xt, skill)
        cf = model(feat.state(xt) * self.mask, feat.goal(g, xt), steps=steps)
        return feat.control_to_action(cf, xt)[0, 0].double().numpy()

    def act(self, x: np.ndarray, skill: int) -> np.ndarray:
        """x (D,) observed state -> u_0 (8,); solves the control ODE only up to the first action."""
        return self.plan(x, skill, steps=1)[0]

    def state_std(self, skill: int) -> np.ndarray:
        return self.feat.std_x[self.index[skill], 0].double().numpy()


# ---- the registry record (nodeil.methods): NODE-IL's sections are dynamics.* and control.*; the
# pipeline fits it in two steps, two dvc stages (the paper's pipeline: the Dynamic-NODE, then the
# Control-NODE through it, frozen), and its policy is the Control-NODE file
DYNAMICS_FILE, CONTROL_FILE = "dynamic_node.pt", "control_node.pt"


def _relative(p: Any) -> bool:
    return p.control.action_frame == "relative"


def _dynamics_step(s: StepInputs) -> FitResult:
    """The Dynamic-NODE ensemble into artifacts/<task>/dynamics/ (it conditions on no goal: the step
    does not read ``inputs``)."""
    path = s.out / DYNAMICS_FILE
    hist, metrics = fit_dynamics(s.task, s.demos, s.bounds, s.splits, s.params.dynamics, _relative(s.params), s.seed,
                                 path, resume_ckpt=s.resume)
    return FitResult({"dynamics": path}, metrics, hist)


def _control_step(s: StepInputs) -> FitResult:
    """The Control-NODE ensemble through the frozen Dynamic-NODE of the dynamics step."""
    path = s.out / CONTROL_FILE
    hist, metrics = fit_control(s.task, s.demos, s.bounds, s.splits, s.params.control,
                                s.task_dir / "dynamics" / DYNAMICS_FILE, s.seed, path, resume_ckpt=s.resume)
    return FitResult({"control": path}, metrics, hist)


def _fit(task: Task, demos: list[Demo], bounds, splits, p: Any, seed: int, out: Path) -> FitResult:
    """Both steps into ``out`` (the sweep's and the contract tests' whole fit)."""
    dyn, ctrl = out / DYNAMICS_FILE, out / CONTROL_FILE
    _, dmetrics = fit_dynamics(task, demos, bounds, splits, p.dynamics, _relative(p), seed, dyn)
    hist, cmetrics = fit_control(task, demos, bounds, splits, p.control, dyn, seed, ctrl)
    return FitResult({"control": ctrl, "dynamics": dyn},
                     {**{f"dynamics_{k}": v for k, v in dmetrics.items()}, **cmetrics},
                     hist)


def _without_dynamics(task: Task, demos: list[Demo], bounds, splits, p: Any, seed: int, out: Path) -> dict[str, Path]:
    """Table V's "w/o Dynamic-NODE": the same Control-NODE fit on the demonstrated actions (no
    dynamics model in its loss) into the file ``out``; what ``_load`` takes."""
    fit_control(task, demos, bounds, splits, p.control, None, seed, out)
    return {"control": out}


def _load(artifacts: dict[str, Path], task: Task, split: int) -> NodeILPolicy:
    return NodeILPolicy(task, artifacts["control"], split)


METHOD = Method("node_il", "NODE-IL", _fit, _load, sections={"dynamics": DynamicsConfig, "control": ControlConfig},
                reads=("inputs", "dynamics", "control"), column=90, studied=True,
                steps=(FitStep("dynamics", _dynamics_step, ("dynamics", "control.action_frame"), "dynamics",
                               "Dynamic-NODE"),
                       FitStep("control", _control_step, ("inputs", "control"), "control", "Control-NODE")),
                artifacts=lambda task_dir: {"control": task_dir / "control" / CONTROL_FILE},
                without_dynamics=_without_dynamics, without_dynamics_reads=("inputs", "control"))
