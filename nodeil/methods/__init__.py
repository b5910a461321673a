"""Method registry: every imitation method the pipeline can fit and evaluate, one record each.

A record (``Method``) holds the method's name, its label in the paper's tables, how to fit it
(``fit(task, demos, bounds, splits, params, seed, out) -> FitResult``: one model per split in
``splits``, its files under ``out``) and how to load one split's trained model as a ``Policy``.
Evaluate, ablate, skill_eval, the sweep, the learning curves, the baseline stage and the report
all go through this table, so a method is named here once.

The implementations are imported inside the record's functions: the stages that only read a
name (most of them, and ``nodeil.registries``) never pay for torch models they do not use, and
the implementation modules never import this registry back.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from nodeil.budgets import task_budgets


@runtime_checkable
class Policy(Protocol):
    """What a trained model is to a rollout (``nodeil.evaluate.rollout``)."""

    def act(self, x: np.ndarray, skill: int) -> np.ndarray:
        """u (8,): the raw TCP-pose action (normalised position, wxyz quaternion, gripper) for state x in
        skill; the quaternion need not be unit (``Task.env_action`` normalises it)."""
        ...

    def plan(self, x: np.ndarray, skill: int) -> np.ndarray:
        """(N, 8): the actions the policy plans from x (N = 1 for single-step policies); plan[0] is act's."""
        ...

    def state_std(self, skill: int) -> np.ndarray:
        """The per-dimension state scale the noise ablation perturbs in (the model's own standardisation)."""
        ...


@dataclass(frozen=True)
class FitResult:
    artifacts: dict[str, Path]  #: what ``Method.load`` takes (file or directory paths by key)
    metrics: dict[str, float]   #: the fit's metrics, its training objective among them
    history: Any                #: the last fit's loss curves (nodeil.train.loop.History)


@dataclass(frozen=True)
class Method:
    name: str
    label: str                  #: as the paper's tables name it
    fit: Callable[..., FitResult]
    load: Callable[[dict[str, Path], Any, int], Policy]
    history_title: str = ""     #: what the loss plot's train / val curves are, when not plain losses


def _dir(artifacts: dict[str, Path], method: str) -> Path:
    if method not in artifacts:
        raise KeyError(f"no artifact directory for method {method!r} (got {sorted(artifacts)}); the evaluate stage "
                       f"passes artifacts/<task>/<method>/ for every method in evaluate.methods")
    return Path(artifacts[method])


# ---- NODE-IL: artifacts are its two checkpoint files ("control", "dynamics") ------------------
def _fit_node_il(task: Any, demos: list, bounds: list, splits: list[dict], p: Any, seed: int, out: Path) -> FitResult:
    from nodeil.methods.node_il import fit_control, fit_dynamics

    dyn, ctrl = out / "dynamic_node.pt", out / "control_node.pt"
    _, dmetrics = fit_dynamics(task, demos, bounds, splits, p.dynamics, p.control.action_frame == "relative", seed, dyn)
    hist, cmetrics = fit_control(task, demos, bounds, splits, p.control, dyn, seed, ctrl)
    return FitResult({"control": ctrl, "dynamics": dyn}, {**{f"dynamics_{k}": v for k, v in dmetrics.items()}, **cmetrics},
                     hist)


def _load_node_il(artifacts: dict[str, Path], task: Any, split: int) -> Policy:
    from nodeil.methods.node_il import NodeILPolicy

    return NodeILPolicy(task, artifacts["control"], split)


# ---- the baselines: artifacts are their directories artifacts/<task>/<method>/ ---------------
def _fit_bc(task: Any, demos: list, bounds: list, splits: list[dict], p: Any, seed: int, out: Path) -> FitResult:
    from nodeil.methods.bc import CHECKPOINT, fit_bc

    hist, metrics = fit_bc(task, demos, bounds, splits, p.bc, seed, out / CHECKPOINT)
    return FitResult({"bc": out}, metrics, hist)


def _load_bc(artifacts: dict[str, Path], task: Any, split: int) -> Policy:
    from nodeil.methods.bc import CHECKPOINT, MLPPolicy

    return MLPPolicy(task, _dir(artifacts, "bc") / CHECKPOINT, split)


def _fit_bco(task: Any, demos: list, bounds: list, splits: list[dict], p: Any, seed: int, out: Path) -> FitResult:
    from nodeil.methods.bco import CHECKPOINT, fit_bco

    hist, metrics = fit_bco(task, demos, bounds, splits, p.bco, seed, out / CHECKPOINT, p.segment.gripper_settle_tol,
                            p.segment.distance_threshold)
    return FitResult({"bco": out}, metrics, hist)


def _load_bco(artifacts: dict[str, Path], task: Any, split: int) -> Policy:
    from nodeil.methods.bco import CHECKPOINT, load_bco_policy

    return load_bco_policy(task, _dir(artifacts, "bco") / CHECKPOINT, split)


def _fit_gail(task: Any, demos: list, bounds: list, splits: list[dict], p: Any, seed: int, out: Path) -> FitResult:
    from nodeil.methods.gail import CHECKPOINT, fit_gail

    hist, metrics = fit_gail(task, demos, bounds, splits, p.gail, seed, out / CHECKPOINT, p.segment.gripper_settle_tol,
                             p.segment.distance_threshold)
    return FitResult({"gail": out}, metrics, hist)


def _load_gail(artifacts: dict[str, Path], task: Any, split: int) -> Policy:
    from nodeil.methods.gail import CHECKPOINT, GAILPolicy

    return GAILPolicy(task, _dir(artifacts, "gail") / CHECKPOINT, split)


def _fit_gp_il(task: Any, demos: list, bounds: list, splits: list[dict], p: Any, seed: int, out: Path) -> FitResult:
    from nodeil.methods.gp_il import fit_gp_il

    _, hist, metrics = fit_gp_il(task, demos, bounds, splits, p.gp_il, p.control, seed, out)
    return FitResult({"gp_il": out}, metrics, hist)


def _load_gp_il(artifacts: dict[str, Path], task: Any, split: int) -> Policy:
    from nodeil.methods.gp_il import load_gp_il_policy

    return load_gp_il_policy(task, _dir(artifacts, "gp_il"), split)


METHODS: dict[str, Method] = {m.name: m for m in (
    Method("node_il", "NODE-IL", _fit_node_il, _load_node_il),
    Method("bc", "BC", _fit_bc, _load_bc),
    Method("gail", "GAIL", _fit_gail, _load_gail, "train: discriminator loss, val: action MSE"),
    Method("bco", "BCO", _fit_bco, _load_bco),
    Method("gp_il", "GP-IL", _fit_gp_il, _load_gp_il),
)}


def method_names() -> list[str]:
    return sorted(METHODS)


def get_method(name: str) -> Method:
    if name not in METHODS:
        raise KeyError(f"unknown method {name!r}; allowed: {', '.join(method_names())}")
    return METHODS[name]


def load_policy(method: str, artifacts: dict[str, Path], task: Any, split: int) -> Policy:
    return get_method(method).load(artifacts, task, split)


def fit_method(method: str, task: Any, demos: list, bounds: list, splits: list[dict], p: Any, seed: int,
               out: Path) -> FitResult:
    """Fit ``method`` on ``splits``' train demos with the budgets in params ``p`` (scaled by the
    task's ``budgets.factor_per_task``); its files go under ``out``."""
    m = get_method(method)
    p = task_budgets(p, task.name)
    out.mkdir(parents=True, exist_ok=True)
    return m.fit(task, demos, bounds, splits, p, seed, out)


def labels() -> dict[str, str]:
    """{name: label} in the tables' column order (the paper's: BC, GAIL, BCO, GP-IL, NODE-IL)."""
    order = ("bc", "gail", "bco", "gp_il", "node_il")
    return {n: METHODS[n].label for n in sorted(METHODS, key=lambda n: order.index(n) if n in order else len(order))}
