"""What a method is to the pipeline: the ``Method`` record each method module registers, the
``Policy`` its trained model is, the ``Budget`` its learning curve scales, its ``FitStep``s and the
``ParamsView`` of the keys it declares it reads.

A method module (any module of ``nodeil.methods`` with a module-level ``METHOD``) holds its
params section (a frozen dataclass), its fit and load functions, and this record; the registry
(``nodeil.methods``) finds it by that attribute. This module imports nothing heavy, and nothing of
the registry, so every method module can import it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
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
    #: more MLflow curves of a fit step ({name: (steps, values)}: GP-IL's marginal likelihood)
    curves: dict[str, tuple[list, list]] = field(default_factory=dict)
    #: more metrics files a fit step writes beside its own, metrics/<task>/<name>.json (GP-IL's table4)
    tables: dict[str, dict] = field(default_factory=dict)


class ParamsView:
    """The params a method declared it reads (``Method.reads`` / ``FitStep.reads``), and nothing else.

    Attribute access as on the whole params: a declared section is the section itself
    (``view.bco``), a declared key is reached through its section (``view.segment.gripper_settle_tol``,
    and no other key of ``segment``). Reading anything else raises an AttributeError naming what the
    record declares, so a method cannot read a key its dvc stages do not track."""

    def __init__(self, values: dict[str, Any], keys: tuple[str, ...]):
        object.__setattr__(self, "_values", values)
        object.__setattr__(self, "_keys", keys)

    @classmethod
    def of(cls, p: Any, keys: tuple[str, ...]) -> ParamsView:
        """The view of params ``p`` for ``keys`` (sections or dotted keys)."""
        tree: dict[str, Any] = {}
        for key in keys:
            *head, leaf = key.split(".")
            node, obj = tree, p
            for part in head:
                obj = getattr(obj, part)
                node = node.setdefault(part, {})
                if not isinstance(node, dict):  # the whole section is declared already
                    break
            else:
                node[leaf] = getattr(obj, leaf)
        return cls(_views(tree, keys), keys)

    def __getattr__(self, name: str) -> Any:
        values = object.__getattribute__(self, "_values")
        if name in values:
            return values[name]
        if name.startswith("__"):
            raise AttributeError(name)
        raise AttributeError(f"params key {name!r} is not among the keys this method's record declares it reads "
                             f"({', '.join(object.__getattribute__(self, '_keys'))}); add it to its reads")

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("a params view is read-only")

    def __reduce__(self) -> tuple:
        return (ParamsView, (object.__getattribute__(self, "_values"), object.__getattribute__(self, "_keys")))

    def __repr__(self) -> str:
        return f"ParamsView({object.__getattribute__(self, '_values')!r})"


def _views(tree: dict[str, Any], keys: tuple[str, ...]) -> dict[str, Any]:
    return {k: ParamsView(_views(v, keys), keys) if isinstance(v, dict) else v for k, v in tree.items()}


@dataclass(frozen=True)
class StepInputs:
    """What a fit step gets from the stage that runs it (``stages/fit.py``)."""

    task: Any                   #: the task, with ``inputs.goal`` where the step reads ``inputs``
    demos: list
    bounds: list                #: per demo, its skills' (start, end) steps
    splits: list[dict]
    params: Any                 #: a ``ParamsView`` of the step's ``reads`` (budgets.factor_per_task applied)
    seed: int
    task_dir: Path              #: artifacts/<task>/: where earlier steps' files are
    out: Path                   #: artifacts/<task>/<FitStep.out>/: this step's files
    resume: Path | None = None  #: where the fit may keep its resume checkpoint


@dataclass(frozen=True)
class FitStep:
    """One fit of a method that the pipeline runs as one dvc stage (``python -m stages.fit --step NAME``).

    A method with no steps of its own is fitted in one step by the task x method matrix stage
    (``baseline@<task>-<method>``); one that lists steps gets a per-task dvc stage for each, named as
    the step (NODE-IL: ``dynamics``, then ``control``; GP-IL: ``gp_il``), in the order listed."""

    name: str                   #: the dvc stage; its metrics file metrics/<task>/<name>.json and MLflow run
    run: Callable[[StepInputs], FitResult]
    reads: tuple[str, ...]      #: the params keys it reads (``StepInputs.params`` holds these alone)
    out: str                    #: its directory under artifacts/<task>/
    title: str                  #: what its loss plot (``out``/loss.png) is titled, before " — <task>"
    curve: str = ""             #: the MLflow name of its loss curves (default: ``name``)
    matrix: bool = False        #: fitted by the task x method matrix stage ``baseline`` (not a stage of its own)
    #: torch threads it runs on (None: base.torch_threads); the matrix's tiny MLPs take 1: with 2 threads on a
    #: shared 2-core machine one BC iteration took 338 ms instead of 7 ms (measured)
    threads: int | None = None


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
    fit: Callable[..., FitResult]  #: (task, demos, bounds, splits, params view, seed, out) -> FitResult: every step
    load: Callable[[dict[str, Path], Any, int], Policy]  #: (artifacts, task, split) -> Policy
    config: type | None = None  #: its params section's dataclass, under its name (None: see ``sections``)
    #: its params sections by name where they are not one section under its name (NODE-IL: dynamics and control)
    sections: dict[str, type] | None = None
    #: the params keys its fit reads (sections or dotted keys; ``fit`` gets a ``ParamsView`` of these alone);
    #: None: ``inputs`` (every method's goal variant) and its own sections. Its dvc stages declare them.
    reads: tuple[str, ...] | None = None
    #: its fits as the pipeline runs them, each a dvc stage of its own; () = one step, ``fit`` itself, in
    #: the task x method matrix stage ``baseline`` (``FitStep``; ``Method.fit_steps``)
    steps: tuple[FitStep, ...] = ()
    #: the artifacts ``load`` takes, from the task's artifacts directory (default: ``methods/<name>/``)
    artifacts: Callable[[Path], dict[str, Path]] | None = None
    budget: Budget | None = None
    history_title: str = ""     #: what the loss plot's train / val curves are, when not plain losses
    column: int = 50            #: position in the tables (the paper's order: BC, GAIL, BCO, GP-IL, NODE-IL)
    #: the method the paper studies: the ablate, ladder and skill_eval stages are its experiments (exactly one
    #: record sets it; ``nodeil.methods.studied``)
    studied: bool = False
    #: its Control-NODE fit without a dynamics model in the loss (Table V's "w/o Dynamic-NODE"):
    #: (task, demos, bounds, splits, params view of ``without_dynamics_reads``, seed, out file) -> what ``load``
    #: takes; run by the ablate stage and the sweep's w/o-dynamics points
    without_dynamics: Callable[..., dict[str, Path]] | None = None
    without_dynamics_reads: tuple[str, ...] = ()

    def params_sections(self) -> dict[str, type]:
        """{section name: dataclass} of the params sections this method adds to the schema."""
        if self.sections is not None:
            return dict(self.sections)
        return {self.name: self.config} if self.config is not None else {}

    def keys(self) -> tuple[str, ...]:
        """The params keys its whole fit reads (``reads``, or ``inputs`` and its own sections)."""
        if self.reads is not None:
            return self.reads
        return ("inputs", *self.params_sections())

    def fit_steps(self) -> tuple[FitStep, ...]:
        """Its steps; a method without steps of its own: one, ``fit`` in the matrix stage, under its name."""
        if self.steps:
            return self.steps
        return (FitStep(self.name, self._matrix_step, self.keys(), f"methods/{self.name}",
                        self.label + (f" ({self.history_title})" if self.history_title else ""),
                        matrix=True, threads=1),)

    def _matrix_step(self, s: StepInputs) -> FitResult:
        return self.fit(s.task, s.demos, s.bounds, s.splits, s.params, s.seed, s.out)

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
