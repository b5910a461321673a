"""GP-IL: the NODE-IL architecture with a Gaussian-process dynamics model in place of Dynamic-NODE.

One GP ensemble member per (split, skill), fitted on a subsample of its train demos'
transitions (nodeil.models.gp); the Control-NODE is then trained exactly as NODE-IL's
(``fit_control``, control.* config) through the GP's posterior mean, and the policy is the same
MPC (``NodeILPolicy``). Artifacts in ``artifacts/<task>/gp_il/``: ``gp_dynamics.pt`` and
``control_node.pt``.

Also here: ``table4``, the paper's Table IV comparison of the two dynamics models (held-out
open-loop TCP errors, training and inference time), measured side by side in one process.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from nodeil.config import OptimConfig, SolverConfig, option
from nodeil.data.demos import Demo
from nodeil.data.features import EnsembleFeatures, MemberStats
from nodeil.data.windows import member_windows, stack_members
from nodeil.methods.base import Budget, FitResult, FitStep, Method, StepInputs, method_dir
from nodeil.methods.node_il import (
    DYNAMICS_FILE,
    CheckpointError,
    DynamicsConfig,
    NodeILPolicy,
    fit_control,
    fit_dynamics,
    load_checkpoint,
    load_dynamics,
    members_of,
    save_checkpoint,
)
from nodeil.models.gp import GPDynamics, GPFitOptions, fit_gp_dynamics
from nodeil.tasks.base import ACTION_DIM, Task
from nodeil.train.loop import History


@dataclass(frozen=True)
class GPILConfig:
    """GP-IL: NODE-IL's Control-NODE trained through a Gaussian-process dynamics model (the paper
    states no GP details: kernel, subsample and budgets here are ours)."""

    n_points: int = option(200, "transitions per (split, skill) GP, subsampled from its train demos (exact GP: O(n^3) "
                           "time, O(n^2) memory per output)", lo=2)
    iterations: int = option(60, "Adam steps on the exact marginal likelihood (kernel hyperparameters)", lo=0)
    lr: float = option(0.1, "Adam learning rate of the hyperparameter fit", lo=0, lo_open=True)
    noise_floor: float = option(1e-4, "lower bound of the GP noise variance (standardised targets): keeps the kernel "
                                "matrix well conditioned", lo=0, lo_open=True)
    control_iterations: int = option(300, "Control-NODE iterations through the GP; 0 = control.optim.iterations (the "
                                     "rest of the Control-NODE config is control.*)", lo=0)
    table4_horizon: int = option(8, "Table IV: open-loop steps of each held-out window the dynamics models roll out",
                                 lo=1)
    table4_windows: int = option(256, "Table IV: held-out windows per (split, skill), seeded subsample (0 = all)", lo=0)
    timing_iterations: int = option(10, "Table IV: Dynamic-NODE training iterations timed beside the GP fit (its "
                                    "training time = per-iteration time x its iterations)", lo=1)


GP_FILE = "gp_dynamics.pt"
CONTROL_FILE = "control_node.pt"


def _transitions(demos: list[Demo], bounds, ids: list[int], skill: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x_t, u_t, x_{t+1}) of every step of ``skill`` in demos ``ids`` (raw units)."""
    x, u, m = member_windows(demos, bounds, ids, skill, 1, "mask")
    keep = m[:, 0] > 0
    return x[keep, 0], u[keep, 0], x[keep, 1]


def _stack_subsample(per_member: Sequence[tuple[np.ndarray, ...]], n_max: int, gen: torch.Generator
                     ) -> tuple[list[torch.Tensor], torch.Tensor]:
    """min(n_max, available) seeded random rows of every member, stacked (E, n, ...) and padded
    with copies of the member's first row; returns the tensors and the real-row counts (E,)."""
    counts = [min(n_max, len(p[0])) for p in per_member]
    if min(counts) < 2:
        raise ValueError(f"GP-IL: a (split, skill) member has {min(counts)} transitions; the GP needs at least 2")
    n = max(counts)
    out: list[list[np.ndarray]] = [[] for _ in per_member[0]]
    for arrays, c in zip(per_member, counts):
        idx = torch.randperm(len(arrays[0]), generator=gen)[:c].sort().values.numpy()
        idx = np.concatenate([idx, np.full(n - c, idx[0])])
        for j, a in enumerate(arrays):
            out[j].append(a[idx])
    return [torch.tensor(np.stack(a), dtype=torch.float32) for a in out], torch.tensor(counts)


# --------------------------------------------------------------------------------------------- GP fit
def fit_gp(task: Task, demos: list[Demo], bounds, splits, cfg: GPILConfig, relative: bool, seed: int,
           out: Path) -> tuple[list[tuple[int, float, float]], dict[str, float]]:
    """Fit the GP ensemble (one member per (split, skill)) and write its checkpoint to ``out``.

    Returns the hyperparameter-fit history [(iteration, -MLL per point, val one-step MSE)] and
    metrics. Feature statistics are computed exactly as for Dynamic-NODE (same train demos), so
    the Control-NODE stage's consistency check applies unchanged.
    """
    members = members_of(len(splits), len(task.skills))
    feat = EnsembleFeatures.from_demos(task, demos, bounds, splits, members, relative)
    gen = torch.Generator().manual_seed(seed)
    (x, u, xn), counts = _stack_subsample([_transitions(demos, bounds, splits[s]["train"], k) for s, k in members],
                                          cfg.n_points, gen)
    # NODE-IL's checkpoint-selection demos (val; train if a split has none): a diagnostic curve only.
    # Equal counts (the smallest member's) so that the plain mean over members is unweighted.
    vt = [_transitions(demos, bounds, splits[s]["val"] or splits[s]["train"], k) for s, k in members]
    (vx, vu, vn), _ = _stack_subsample(vt, min(256, min(len(t[0]) for t in vt)), gen)
    t0 = time.perf_counter()
    model, hist = fit_gp_dynamics(feat.state(x), feat.action(u), feat.state(xn),
                                  GPFitOptions(cfg.iterations, cfg.lr, cfg.noise_floor), seed,
                                  val=(feat.state(vx), feat.action(vu), feat.state(vn)), counts=counts)
    train_s = time.perf_counter() - t0
    save_checkpoint(out, "gp_dynamics", model, {
        "config": dataclasses.asdict(cfg), "members": members, "stats": [s.to_dict() for s in feat.stats],
        "relative": relative, "task": task.name, "state_dim": task.state_dim, "n_points": int(x.shape[1]),
        "counts": counts.tolist()})
    metrics = {"gp_train_seconds": train_s, "gp_n_points_max": float(counts.max()),
               "gp_n_points_min": float(counts.min()),
               "gp_val_one_step_mse": hist[-1][2] if hist else float("nan"),
               "gp_neg_mll_final": hist[-1][1] if hist else float("nan")}
    return hist, metrics


def load_gp(path: Path, task: Task, members: list[tuple[int, int]] | None = None
            ) -> tuple[GPDynamics, EnsembleFeatures, dict[str, Any]]:
    """Load the GP ensemble, or only the given (split, skill) members (a ``DynamicsLoader``)."""
    ck = load_checkpoint(path, "gp_dynamics")
    if ck.get("task") != task.name or ck.get("state_dim") != task.state_dim:
        raise CheckpointError(f"checkpoint {path} is for task {ck.get('task')!r} with state_dim "
                              f"{ck.get('state_dim')}, not {task.name!r} ({task.state_dim})")
    stored = [tuple(m) for m in ck["members"]]
    model = GPDynamics(len(stored), task.state_dim, ACTION_DIM, int(ck["n_points"]))
    try:
        model.load_state_dict(ck["state_dict"])
    except RuntimeError as e:
        raise CheckpointError(f"checkpoint {path} does not match its GP shape ({str(e).splitlines()[0]}); "
                              f"rerun the gp_il stage") from e
    stats = [MemberStats.from_dict(d) for d in ck["stats"]]
    if members is not None and list(members) != stored:
        missing = [m for m in members if m not in stored]
        if missing:
            raise CheckpointError(f"{path} has no GP for (split, skill) {missing}; rerun the gp_il stage")
        idx = [stored.index(m) for m in members]
        model, stats = model.select(idx), [stats[i] for i in idx]
        ck = {**ck, "members": list(members)}
    return model, EnsembleFeatures(task, stats, ck["relative"]), ck


# --------------------------------------------------------------------------------------------- GP-IL
def fit_gp_il(task: Task, demos: list[Demo], bounds, splits, gcfg: GPILConfig, ccfg, seed: int, out_dir: Path,
              resume_ckpt: Path | None = None) -> tuple[list[tuple[int, float, float]], History, dict[str, float]]:
    """GP fit, then the Control-NODE through the GP's mean; writes both checkpoints into ``out_dir``."""
    relative = ccfg.action_frame == "relative"
    gp_hist, metrics = fit_gp(task, demos, bounds, splits, gcfg, relative, seed, out_dir / GP_FILE)
    ccfg = ccfg.for_task(task.name)
    if gcfg.control_iterations:
        # GP-IL's own budget wins over the Control-NODE's per-task iterations (for_task is applied
        # again inside fit_control: clear the override so it cannot put NODE-IL's budget back)
        ccfg = dataclasses.replace(ccfg, iterations_per_task={},
                                   optim=dataclasses.replace(ccfg.optim, iterations=gcfg.control_iterations))
    chist, cmetrics = fit_control(task, demos, bounds, splits, ccfg, out_dir / GP_FILE, seed, out_dir / CONTROL_FILE,
                                  resume_ckpt, dynamics_loader=load_gp)
    metrics.update({f"control_{k}": v for k, v in cmetrics.items()})
    metrics["control_iterations"] = float(ccfg.optim.iterations)
    metrics["train_seconds"] = metrics["gp_train_seconds"] + cmetrics["train_seconds"]
    return gp_hist, chist, metrics


def load_gp_il_policy(task: Task, directory: Path, split: int) -> NodeILPolicy:
    """The registry's loader: MPC with the Control-NODE trained through the GP (``directory``/control_node.pt)."""
    path = Path(directory) / CONTROL_FILE
    policy = NodeILPolicy(task, path, split)
    if not policy.with_dynamics:
        raise CheckpointError(f"{path} was trained without a dynamics model; it is not a GP-IL policy")
    return policy


# --------------------------------------------------------------------------------------------- Table IV
def _quat_angle_deg(q1: torch.Tensor, q2: torch.Tensor) -> torch.Tensor:
    """Rotation angle between (non-normalised) quaternions, sign-invariant, in degrees."""
    q1 = q1 / q1.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    q2 = q2 / q2.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    dot = (q1 * q2).sum(-1).abs().clamp(max=1.0)
    return torch.rad2deg(2 * torch.acos(dot))


@torch.no_grad()
def open_loop_errors(task: Task, model, feat: EnsembleFeatures, x: torch.Tensor, u: torch.Tensor,
                     m: torch.Tensor) -> dict[str, np.ndarray]:
    """Roll demo actions u (E, B, H, 8) open loop from x[:, :, 0]; TCP errors against x[:, :, 1:].

    Returns per-member (E,) masked means: translation over all H steps (m), rotation (deg), and the
    same at the window's last step.
    """
    pred = feat.state_inv(model.rollout(feat.state(x[:, :, 0]), feat.action(u)))
    tcp = task.part_slice("tcp_pose")
    p, q = pred[..., tcp][..., :3], pred[..., tcp][..., 3:7]
    pt, qt = x[:, :, 1:][..., tcp][..., :3], x[:, :, 1:][..., tcp][..., 3:7]
    et, er = (p - pt).norm(dim=-1), _quat_angle_deg(q, qt)  # (E, B, H)
    w, wl = m, m[..., -1]
    return {
        "translation_m": ((et * w).sum((1, 2)) / w.sum((1, 2)).clamp_min(1)).double().numpy(),
        "rotation_deg": ((er * w).sum((1, 2)) / w.sum((1, 2)).clamp_min(1)).double().numpy(),
        "final_translation_m": ((et[..., -1] * wl).sum(1) / wl.sum(1).clamp_min(1)).double().numpy(),
        "final_rotation_deg": ((er[..., -1] * wl).sum(1) / wl.sum(1).clamp_min(1)).double().numpy(),
    }


def _step_latency_ms(model, x: torch.Tensor, u: torch.Tensor, reps: int = 100) -> float:
    with torch.no_grad():
        for _ in range(5):
            model.step(x, u)
        t0 = time.perf_counter()
        for _ in range(reps):
            model.step(x, u)
    return (time.perf_counter() - t0) / reps * 1000


def table4(task: Task, demos: list[Demo], bounds, splits, dynamics_path: Path, gp_path: Path, cfg: GPILConfig,
           seed: int, scratch: Path, gp_train_seconds: float) -> dict[str, Any]:
    """Table IV: Dynamic-NODE vs the GP dynamics model, side by side in this process.

    E_T / E_R: TCP translation (m) / rotation (deg) error when each model rolls the recorded demo
    actions open loop over ``cfg.table4_horizon``-step windows starting at every step of every
    skill of each split's *test* demos (seen by neither model nor by any checkpoint selection);
    mean +- std over splits of each split's mean over its skills. Training time: the GP's is its
    fit's wall time in this stage (``gp_train_seconds``); Dynamic-NODE's is ``timing_iterations``
    iterations of its own training code, here, times its configured iterations. Inference: one
    batch-1 step of one member (what a single MPC rollout step costs).
    """
    members = members_of(len(splits), len(task.skills))
    dyn, dfeat, dck = load_dynamics(dynamics_path, task, members)
    gp, gfeat, _ = load_gp(gp_path, task, members)
    H = cfg.table4_horizon
    wins = stack_members([member_windows(demos, bounds, splits[s]["test"], k, H, "mask") for s, k in members])
    gen = torch.Generator().manual_seed(seed + 4)
    x, u, m = wins.subset(cfg.table4_windows or int(wins.count.max()), gen)
    out: dict[str, Any] = {"horizon": H, "windows_per_member": int(x.shape[1]), "held_out": "test demos (recorded)"}
    split_of = np.array([s for s, _ in members])
    for name, model, feat in (("dynamic_node", dyn, dfeat), ("gp", gp, gfeat)):
        errs = open_loop_errors(task, model, feat, x, u, m)
        for key, per_member in errs.items():
            per_split = np.array([per_member[split_of == s].mean() for s in sorted(set(split_of))])
            out[f"{name}.E_{key}_mean"] = float(per_split.mean())
            out[f"{name}.E_{key}_std"] = float(per_split.std())
    # training time, measured here beside the GP fit (same machine, same load)
    dc = dck["config"]
    dcfg = DynamicsConfig(**{**dc, "solver": SolverConfig(**dc["solver"]), "optim": OptimConfig(**dc["optim"])})
    short = dataclasses.replace(dcfg, optim=dataclasses.replace(dcfg.optim, iterations=cfg.timing_iterations,
                                                                val_every=cfg.timing_iterations))
    _, dm = fit_dynamics(task, demos, bounds, splits, short, dck["relative"], seed, scratch / "timing_dynamic_node.pt")
    (scratch / "timing_dynamic_node.pt").unlink(missing_ok=True)
    per_it = dm["train_seconds"] / cfg.timing_iterations
    out["dynamic_node.train_seconds_per_iteration"] = per_it
    out["dynamic_node.train_iterations"] = dcfg.optim.iterations
    out["dynamic_node.train_seconds"] = per_it * dcfg.optim.iterations
    out["gp.train_seconds"] = gp_train_seconds
    out["gp.train_iterations"] = cfg.iterations
    out["gp.n_points"] = int(gp.train_z.shape[1])
    # inference: one member, batch 1
    x1 = dfeat.state(x[:, :1, 0])[:1]  # member 0's features of one held-out state and action
    u1 = dfeat.action(u[:, :1, 0])[:1]
    dyn1, _, _ = load_dynamics(dynamics_path, task, members[:1])
    out["dynamic_node.step_ms"] = _step_latency_ms(dyn1, x1, u1)
    out["gp.step_ms"] = _step_latency_ms(gp.select([0]), x1, u1)
    out["members"] = len(members)
    return out


# ---- the registry record (nodeil.methods): artifacts are the directory artifacts/<task>/methods/gp_il/;
# its section is gp_il.*, and it reads control.* (its Control-NODE is NODE-IL's). Its one fit step, a dvc
# stage of its own, also writes Table IV, which rolls out NODE-IL's Dynamic-NODE (the dynamics step's) beside the GP
def _fit(task: Task, demos: list[Demo], bounds, splits, p: Any, seed: int, out: Path) -> FitResult:
    _, hist, metrics = fit_gp_il(task, demos, bounds, splits, p.gp_il, p.control, seed, out)
    return FitResult({"gp_il": out}, metrics, hist)


def _step(s: StepInputs) -> FitResult:
    """GP-IL into artifacts/<task>/methods/gp_il/, and Table IV (metrics/<task>/table4.json)."""
    p = s.params
    gp_hist, chist, metrics = fit_gp_il(s.task, s.demos, s.bounds, s.splits, p.gp_il, p.control, s.seed, s.out,
                                        resume_ckpt=s.resume)
    its = [h[0] for h in gp_hist]
    t4 = table4(s.task, s.demos, s.bounds, s.splits, s.task_dir / "dynamics" / DYNAMICS_FILE, s.out / GP_FILE, p.gp_il,
                s.seed, s.task_dir, metrics["gp_train_seconds"])
    return FitResult({"gp_il": s.out}, metrics, chist,
                     curves={"gp_neg_mll": (its, [h[1] for h in gp_hist]),
                             "gp_val_one_step_mse": (its, [h[2] for h in gp_hist])},
                     tables={"table4": t4})


def _load(artifacts: dict[str, Path], task: Task, split: int) -> Any:
    return load_gp_il_policy(task, method_dir(artifacts, "gp_il"), split)


def _rounded(key: str, value: float, section: GPILConfig) -> int:
    return max(2 if key == "n_points" else 1, int(round(value)))  # a GP needs two points


def _resolve(p: Any, key: str, task_name: str) -> int:
    """control_iterations 0 means the Control-NODE's own iterations for the task."""
    value = int(getattr(p.gp_il, key))
    if key == "control_iterations" and value == 0:
        value = p.control.for_task(task_name).optim.iterations
    return value


READS = ("inputs", "gp_il", "control")
METHOD = Method("gp_il", "GP-IL", _fit, _load, config=GPILConfig, reads=READS, column=40,
                steps=(FitStep("gp_il", _step, READS, "methods/gp_il", "GP-IL Control-NODE", curve="gp_il_control"),),
                budget=Budget(("control_iterations", "n_points"), "Control-NODE iterations (GP points scaled alike)",
                              "control_val_loss_best", _rounded, _resolve))
