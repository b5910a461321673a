"""Train any registered method from (demos, skill bounds, splits) into a folder of artifacts.

The per-method stages call their own fit functions; this registry exists for the code that
retrains every method the same way on other data, e.g. the data-efficiency sweep
(``nodeil.sweep``). A trainer returns the ``artifacts`` dict that ``load_policy`` takes.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

Trainer = Callable[..., dict[str, Path]]


def _node_il(task: Any, demos: list, bounds: list, splits: list[dict], p: Any, seed: int, out: Path) -> dict[str, Path]:
    from nodeil.methods.node_il import fit_control, fit_dynamics

    dyn, ctrl = out / "dynamic_node.pt", out / "control_node.pt"
    fit_dynamics(task, demos, bounds, splits, p.dynamics, p.control.action_frame == "relative", seed, dyn)
    fit_control(task, demos, bounds, splits, p.control, dyn, seed, ctrl)
    return {"control": ctrl, "dynamics": dyn}


def _bc(task: Any, demos: list, bounds: list, splits: list[dict], p: Any, seed: int, out: Path) -> dict[str, Path]:
    from nodeil.methods.bc import CHECKPOINT, fit_bc

    fit_bc(task, demos, bounds, splits, p.bc, seed, out / CHECKPOINT)
    return {"bc": out}


def _bco(task: Any, demos: list, bounds: list, splits: list[dict], p: Any, seed: int, out: Path) -> dict[str, Path]:
    from nodeil.methods.bco import CHECKPOINT, fit_bco

    fit_bco(task, demos, bounds, splits, p.bco, seed, out / CHECKPOINT, p.segment.gripper_settle_tol,
            p.segment.distance_threshold)
    return {"bco": out}


def _gail(task: Any, demos: list, bounds: list, splits: list[dict], p: Any, seed: int, out: Path) -> dict[str, Path]:
    from nodeil.methods.gail import CHECKPOINT, fit_gail

    fit_gail(task, demos, bounds, splits, p.gail, seed, out / CHECKPOINT, p.segment.gripper_settle_tol,
             p.segment.distance_threshold)
    return {"gail": out}


def _gp_il(task: Any, demos: list, bounds: list, splits: list[dict], p: Any, seed: int, out: Path) -> dict[str, Path]:
    from nodeil.methods.gp_il import fit_gp_il

    fit_gp_il(task, demos, bounds, splits, p.gp_il, p.control, seed, out)
    return {"gp_il": out}


_TRAINERS: dict[str, Trainer] = {"node_il": _node_il, "bc": _bc, "bco": _bco, "gail": _gail, "gp_il": _gp_il}


def train_method(method: str, task: Any, demos: list, bounds: list, splits: list[dict], p: Any, seed: int,
                 out: Path) -> dict[str, Path]:
    """Fit ``method`` on ``splits``' train demos with the budgets in params ``p``; artifacts go under ``out``."""
    if method not in _TRAINERS:
        raise KeyError(f"method {method!r} has no trainer; trainable: {', '.join(sorted(_TRAINERS))}")
    out.mkdir(parents=True, exist_ok=True)
    return _TRAINERS[method](task, demos, bounds, splits, p, seed, out)
