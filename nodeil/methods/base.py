"""What a method is to the pipeline: the ``Method`` record each method module registers, the
``Policy`` its trained model is, and the ``Budget`` its learning curve scales.

A method module (any module of ``nodeil.methods`` with a module-level ``METHOD``) holds its
params section (a frozen dataclass), its fit and load functions, and this record; the registry
(``nodeil.methods``) finds it by that attribute. This module imports nothing heavy, and nothing of
the registry, so every method module can import it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np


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


def _whole(key: str, value: float, section: Any) -> int:
    return max(1, int(round(value)))


@dataclass(frozen=True)
class Budget:
    """A method's training budget: the keys of its params section that the learning curves
    (``curves.factors``) and ``budgets.factor_per_task`` scale together; the first is the curve's x axis."""

    keys: tuple[str, ...]
    unit: str                   #: what the first key counts, for the curve's x label
    objective: str              #: the fit metric that is the training objective (lower is better)
    #: a scaled value as the section takes it: (key, value, section) -> int (default: rounded, at least 1)
    rounded: Callable[[str, float, Any], int] = _whole
    #: the value a key means for params p and a task, where the section's value is a stand-in
    #: (GP-IL's control_iterations 0 = the Control-NODE's iterations); None: the value itself
    resolve: Callable[[Any, str, str], int] | None = None


@dataclass(frozen=True)
class Method:
    name: str                   #: the registry key, and the name of its params section when ``config`` is set
    label: str                  #: as the paper's tables name it
    fit: Callable[..., FitResult]  #: (task, demos, bounds, splits, params, seed, out) -> FitResult
    load: Callable[[dict[str, Path], Any, int], Policy]  #: (artifacts, task, split) -> Policy
    config: type | None = None  #: its params section's dataclass (None: it reads pipeline sections only)
    #: the dvc stage that fits it: "baseline" (the task x method matrix, ``baseline.methods``) or its own
    stage: str = "baseline"
    #: the artifacts ``load`` takes, from the task's artifacts directory (default: ``methods/<name>/``)
    artifacts: Callable[[Path], dict[str, Path]] | None = None
    budget: Budget | None = None
    history_title: str = ""     #: what the loss plot's train / val curves are, when not plain losses
    column: int = 50            #: position in the tables (the paper's order: BC, GAIL, BCO, GP-IL, NODE-IL)

    def artifact_paths(self, task_dir: Path) -> dict[str, Path]:
        """What ``load`` takes for the task whose artifacts are under ``task_dir`` (artifacts/<task>/)."""
        if self.artifacts is not None:
            return self.artifacts(Path(task_dir))
        return {self.name: Path(task_dir) / "methods" / self.name}


def method_dir(artifacts: dict[str, Path], method: str) -> Path:
    """The directory artifacts/<task>/methods/<method>/ from an artifacts map, or a KeyError that says why."""
    if method not in artifacts:
        raise KeyError(f"no artifact directory for method {method!r} (got {sorted(artifacts)}); the stages pass "
                       f"nodeil.methods.artifact_map(artifacts/<task>, methods) for every method they load")
    return Path(artifacts[method])
