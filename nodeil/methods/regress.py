"""Standardised ensemble MLP regression: the supervised core BC and BCO share.

One ensemble member per split (parameters carry a leading member axis E, see
nodeil.models.ode.EnsembleLinear), so the five splits train in one batched model and each keeps
its own best-validation weights (nodeil.train.loop.fit selects per member). Inputs and targets
are standardised with each member's *train* statistics, stored as buffers so that a checkpoint
holds everything ``predict`` needs.
"""

from __future__ import annotations

import dataclasses
import sys
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from nodeil.config import OptimConfig
from nodeil.data.features import STD_FLOOR
from nodeil.models.ode import EnsembleLinear
from nodeil.pipeline.io import atomic_path, load_torch
from nodeil.train.loop import History, fit

#: targets are small per-step offsets (a few mm in normalised units): a coarser floor would
#: shrink their standardised scale and make the regression sloppy
TARGET_STD_FLOOR = 1e-4


class CheckpointError(ValueError):
    pass


@dataclasses.dataclass
class MemberData:
    """One member's samples: inputs (n, I), targets (n, O), float64."""

    inputs: np.ndarray
    targets: np.ndarray

    def __post_init__(self) -> None:
        if len(self.inputs) != len(self.targets) or len(self.inputs) == 0:
            raise ValueError(f"member data needs matching, non-empty inputs/targets; got {self.inputs.shape} / "
                             f"{self.targets.shape}")


class EnsembleRegressor(nn.Module):
    """raw inputs (E, B, I) -> raw targets (E, B, O), one MLP (``layers`` x ``hidden``, ReLU) per member.

    ``unscaled_targets``: target dims left unstandardised (a +-1 gripper flag: a floored std
    would turn its switch into a huge target).
    """

    mean_in: torch.Tensor
    std_in: torch.Tensor
    mean_out: torch.Tensor
    std_out: torch.Tensor

    def __init__(self, members: int, d_in: int, d_out: int, hidden: int, layers: int):
        super().__init__()
        dims = [d_in] + [hidden] * layers
        self.hidden = nn.ModuleList(EnsembleLinear(members, a, b) for a, b in zip(dims[:-1], dims[1:]))
        self.out = EnsembleLinear(members, hidden, d_out)
        for name, d in (("mean_in", d_in), ("std_in", d_in), ("mean_out", d_out), ("std_out", d_out)):
            self.register_buffer(name, torch.zeros(members, 1, d) if name.startswith("mean")
                                 else torch.ones(members, 1, d))

    def set_stats(self, data: list[MemberData], unscaled_targets: list[int]) -> None:
        for e, d in enumerate(data):
            self.mean_in[e, 0] = torch.tensor(d.inputs.mean(0))
            self.std_in[e, 0] = torch.tensor(np.maximum(d.inputs.std(0), STD_FLOOR))
            mo, so = d.targets.mean(0), np.maximum(d.targets.std(0), TARGET_STD_FLOOR)
            mo[unscaled_targets], so[unscaled_targets] = 0.0, 1.0
            self.mean_out[e, 0], self.std_out[e, 0] = torch.tensor(mo), torch.tensor(so)

    def forward_std(self, xs: torch.Tensor) -> torch.Tensor:
        """Standardised inputs (E, B, I) -> standardised targets (E, B, O)."""
        h = xs
        for layer in self.hidden:
            h = torch.relu(layer(h))
        return self.out(h)

    def predict(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward_std((x - self.mean_in) / self.std_in) * self.std_out + self.mean_out


class _Stacked:
    """Members' samples padded into (E, N_max, .) tensors; batches are drawn per member from its own rows."""

    def __init__(self, data: list[MemberData]):
        n = max(len(d.inputs) for d in data)
        self.counts = torch.tensor([len(d.inputs) for d in data], dtype=torch.float64)
        self.x = torch.zeros(len(data), n, data[0].inputs.shape[1])
        self.y = torch.zeros(len(data), n, data[0].targets.shape[1])
        for e, d in enumerate(data):
            self.x[e, : len(d.inputs)] = torch.tensor(d.inputs, dtype=torch.float32)
            self.y[e, : len(d.targets)] = torch.tensor(d.targets, dtype=torch.float32)

    def sample(self, batch: int, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        idx = (torch.rand(len(self.counts), batch, generator=gen, dtype=torch.float64) * self.counts[:, None]).long()
        take = idx[..., None]
        return (torch.take_along_dim(self.x, take.expand(-1, -1, self.x.shape[-1]), 1),
                torch.take_along_dim(self.y, take.expand(-1, -1, self.y.shape[-1]), 1))

    def all_padded(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(x, y, mask (E, N_max)) for a full-data validation pass."""
        mask = (torch.arange(self.x.shape[1])[None, :] < self.counts[:, None]).float()
        return self.x, self.y, mask


def fit_regressor(name: str, train: list[MemberData], val: list[MemberData], hidden: int, layers: int,
                  optim: OptimConfig, seed: int, unscaled_targets: list[int], input_noise: float = 0.0
                  ) -> tuple[EnsembleRegressor, History]:
    """Fit one member per entry of ``train``; each keeps its best weights on its ``val`` MSE.

    ``input_noise``: std (standardised units) of Gaussian noise on the training inputs, targets
    unchanged — teaches the regression to act sensibly slightly off the demonstrations.
    """
    torch.manual_seed(seed)
    d_in, d_out = train[0].inputs.shape[1], train[0].targets.shape[1]
    model = EnsembleRegressor(len(train), d_in, d_out, hidden, layers)
    model.set_stats(train, unscaled_targets)
    tr, va = _Stacked(train), _Stacked(val)
    vx, vy, vm = va.all_padded()

    def loss_on(x: torch.Tensor, y: torch.Tensor, gen: torch.Generator | None = None) -> torch.Tensor:
        xs = (x - model.mean_in) / model.std_in
        if gen is not None and input_noise > 0:
            xs = xs + input_noise * torch.randn(xs.shape, generator=gen)
        return (model.forward_std(xs) - (y - model.mean_out) / model.std_out).pow(2).mean(-1)

    def train_loss(gen: torch.Generator) -> torch.Tensor:
        x, y = tr.sample(optim.batch_size, gen)
        return loss_on(x, y, gen).mean(1)

    def val_loss() -> torch.Tensor:
        return (loss_on(vx, vy) * vm).sum(1) / vm.sum(1)

    hist = fit(name, model, train_loss, val_loss, optim, seed)
    model.eval()
    return model, hist


def regressor_meta(model: EnsembleRegressor, hidden: int, layers: int) -> dict[str, Any]:
    return {"members": model.mean_in.shape[0], "d_in": model.mean_in.shape[-1], "d_out": model.mean_out.shape[-1],
            "hidden": hidden, "layers": layers}


def rebuild_regressor(meta: dict[str, Any], state_dict: dict[str, torch.Tensor], path: Path) -> EnsembleRegressor:
    model = EnsembleRegressor(meta["members"], meta["d_in"], meta["d_out"], meta["hidden"], meta["layers"])
    try:
        model.load_state_dict(state_dict)
    except RuntimeError as e:
        raise CheckpointError(f"checkpoint {path} does not match its stored shapes ({str(e).splitlines()[0]}); "
                              f"rerun the stage that wrote it") from e
    model.eval()
    return model


def canonical(obj: Any) -> Any:
    """``obj`` rebuilt with every string interned and every dict, list and tuple new, tensors kept.

    torch.save pickles with a memo keyed by object identity, so equal payloads can be saved as
    different bytes: one assembled from worker results (nodeil.pipeline.pool) holds separate copies of
    strings that an in-process one shares. Rebuilt, the bytes depend on the values only."""
    if isinstance(obj, str):
        return sys.intern(obj)
    if isinstance(obj, OrderedDict):
        out = OrderedDict((canonical(k), canonical(v)) for k, v in obj.items())
        if hasattr(obj, "_metadata"):  # a module state_dict's per-module versions
            out._metadata = canonical(obj._metadata)  # type: ignore[attr-defined]
        return out
    if isinstance(obj, dict):
        return {canonical(k): canonical(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [canonical(v) for v in obj]
    if isinstance(obj, tuple):
        return tuple(canonical(v) for v in obj)
    return obj


def goal_entry(task: Any) -> dict[str, str]:
    """What a checkpoint records of the task's goal variant (``inputs.goal``): {"goal": variant}, or
    nothing for the derived goal, so that the default's checkpoints keep their bytes (a checkpoint
    without the entry, every one older than inputs.goal included, was fit on the derived goal)."""
    return {} if task.goal_variant == "derived" else {"goal": task.goal_variant}


def recorded_goal(task: Any, ck: dict[str, Any]) -> Any:
    """The task with the goal variant checkpoint ``ck`` was fit on (``goal_entry``)."""
    return task.with_goal(ck.get("goal", "derived"))


def save_checkpoint(path: Path, kind: str, payload: dict[str, Any]) -> None:
    with atomic_path(path) as tmp:
        torch.save(canonical({"kind": kind, **payload}), tmp)


def load_checkpoint(path: Path, kind: str, task_name: str, state_dim: int) -> dict[str, Any]:
    """Load a baseline checkpoint and check it is the expected kind, for this task's state layout."""
    path = Path(path)
    if not path.exists():
        raise CheckpointError(f"checkpoint {path} is missing: run the stage that writes it (dvc repro)")
    try:
        ck = load_torch(path)
    except Exception as e:
        raise CheckpointError(f"checkpoint {path} is unreadable ({type(e).__name__}: {e}); delete it and rerun "
                              f"its stage") from e
    if not isinstance(ck, dict) or ck.get("kind") != kind:
        got = ck.get("kind") if isinstance(ck, dict) else type(ck).__name__
        raise CheckpointError(f"checkpoint {path} holds {got!r}, expected {kind!r}")
    if ck.get("task") != task_name or ck.get("state_dim") != state_dim:
        raise CheckpointError(f"checkpoint {path} is for task {ck.get('task')!r} with state_dim {ck.get('state_dim')}, "
                              f"not {task_name!r} ({state_dim}); rerun its stage")
    return ck
