"""Method registry: every imitation method the pipeline can fit and evaluate, one record each.

A method is one module of this package that defines ``METHOD`` (a ``nodeil.methods.base.Method``):
its params sections (``config``, a dataclass, or ``sections``), the keys its fit reads (``reads``),
how to fit it (``fit(task, demos, bounds, splits, params, seed, out) -> FitResult``: one model per
split, its files under ``out``), the fit steps the pipeline runs as dvc stages (``steps``; none: one
step in the task x method matrix stage), how to load one split's trained model as a ``Policy``, its
learning-curve ``Budget`` and its label in the tables. The registry finds the modules by that
attribute, so a new method is its module plus its params section: the schema takes the section
from the record (``method_sections``), the fit stage (``stages/fit.py``: the matrix over
``baseline.methods`` and every record's own steps), evaluate, the sweep, the learning curves and
the report all go through this table, and contract tests are parametrized over ``method_names()``.

A fit gets the keys it declares and nothing else (``method_inputs``: a ``ParamsView``), and the task
with the goal variant every method reads (``inputs.goal``): so dvc.yaml's params of the stages that
fit a method follow from its record (tests/test_structure.py compares them).

Helper modules without ``METHOD`` (``base``, ``regress``, ``policy_env``) are imported and skipped.
This module imports no method module by name (it finds them with ``pkgutil``), and no method
module imports it back.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import pkgutil
from pathlib import Path
from typing import Any

from nodeil.config import replace_path
from nodeil.methods.base import Budget, FitResult, FitStep, Method, ParamsView, Policy

__all__ = ["Budget", "FitResult", "FitStep", "Method", "ParamsView", "Policy", "artifact_map", "budget",
           "budget_methods", "fit_method", "fit_step", "get_method", "labels", "load_policy", "matrix_methods",
           "method_inputs", "method_names", "method_sections", "scaled_params", "studied", "task_budgets"]


@functools.cache
def _registry() -> dict[str, Method]:
    found: dict[str, Method] = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        record = getattr(module, "METHOD", None)
        if record is None:
            continue
        if not isinstance(record, Method):
            raise TypeError(f"{module.__name__}.METHOD is a {type(record).__name__}, not a nodeil.methods.base.Method")
        if record.name in found:
            raise ValueError(f"method {record.name!r} is registered twice ({module.__name__} and another module)")
        found[record.name] = record
    steps = [s.name for m in found.values() for s in m.fit_steps()]
    twice = sorted({s for s in steps if steps.count(s) > 1})
    if twice:
        raise ValueError(f"fit step {twice[0]!r} is named by two method records; a step is a dvc stage: rename one")
    return found


def method_names() -> list[str]:
    return sorted(_registry())


def get_method(name: str) -> Method:
    methods = _registry()
    if name not in methods:
        raise KeyError(f"unknown method {name!r}; allowed: {', '.join(method_names())}")
    return methods[name]


def method_sections() -> dict[str, type]:
    """{section name: dataclass} of every method's params sections (the schema's method part)."""
    out: dict[str, type] = {}
    for name, m in sorted(_registry().items()):
        for section, cls in m.params_sections().items():
            if section in out:
                raise ValueError(f"params section {section!r} is declared by two method records ({name} and another)")
            out[section] = cls
    return out


def matrix_methods() -> list[str]:
    """The methods the task x method matrix stage (``baseline.methods``) can fit: those without fit
    steps of their own. Read by the fit stage's choices, the checks of ``baseline.methods`` and
    ``evaluate.methods`` (nodeil.registries) and ``nodeil.pipeline.timings.stage_name``."""
    return [n for n in method_names() if all(s.matrix for s in get_method(n).fit_steps())]


def fit_step(name: str) -> tuple[Method, FitStep]:
    """The record and the fit step named ``name`` (a dvc stage of its own, or a matrix method's name)."""
    for m in _registry().values():
        for s in m.fit_steps():
            if s.name == name:
                return m, s
    allowed = [s.name for n in method_names() for s in get_method(n).fit_steps()]
    raise KeyError(f"unknown fit step {name!r}; allowed: {', '.join(allowed)}")


def studied() -> Method:
    """The method the paper studies (its record's ``studied``): the ablate, ladder and skill_eval stages'."""
    found = [m for m in _registry().values() if m.studied]
    if len(found) != 1:
        raise ValueError(f"exactly one method record sets studied=True; found {[m.name for m in found]}")
    return found[0]


def method_inputs(p: Any, task: Any, keys: tuple[str, ...]) -> tuple[Any, ParamsView]:
    """What a fit that declares ``keys`` gets: the task (with the goal variant ``inputs.goal`` where the
    keys hold ``inputs``: every method's policy sees the same goal) and a ``ParamsView`` of the keys."""
    if "inputs" in keys:
        task = task.with_goal(p.inputs.goal)
    return task, ParamsView.of(p, keys)


def labels() -> dict[str, str]:
    """{name: label} in the tables' column order (the paper's: BC, GAIL, BCO, GP-IL, NODE-IL; new methods
    before NODE-IL)."""
    return {m.name: m.label for m in sorted(_registry().values(), key=lambda m: (m.column, m.name))}


def artifact_map(task_dir: str | Path, methods: list[str]) -> dict[str, Path]:
    """What ``load_policy`` takes for each of ``methods`` of the task whose artifacts are under
    ``task_dir`` (artifacts/<task>/), merged into one map (the keys are distinct by construction)."""
    out: dict[str, Path] = {}
    for name in methods:
        out.update(get_method(name).artifact_paths(Path(task_dir)))
    return out


def load_policy(method: str, artifacts: dict[str, Path], task: Any, split: int) -> Policy:
    return get_method(method).load(artifacts, task, split)


def fit_method(method: str, task: Any, demos: list, bounds: list, splits: list[dict], p: Any, seed: int,
               out: Path) -> FitResult:
    """Fit ``method`` on ``splits``' train demos with the budgets in params ``p`` (scaled by the
    task's ``budgets.factor_per_task``); its files go under ``out``."""
    m = get_method(method)
    task, view = method_inputs(task_budgets(p, task.name), task, m.keys())
    out.mkdir(parents=True, exist_ok=True)
    return m.fit(task, demos, bounds, splits, view, seed, out)


# ---- budgets: what the learning curves and budgets.factor_per_task scale -------------------------
def budget_methods() -> list[str]:
    """The methods with a learning-curve budget (``Method.budget``)."""
    return [n for n in method_names() if get_method(n).budget is not None]


def _budget(method: str) -> Budget:
    b = get_method(method).budget if method in _registry() else None
    if b is None:
        raise KeyError(f"method {method!r} has no learning-curve budget; allowed: {', '.join(budget_methods())}")
    return b


def _get(obj: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def resolved_budget(p: Any, method: str, key: str, task_name: str) -> int:
    """The value of one budget key as the method's fit uses it (``Budget.resolve``)."""
    b = _budget(method)
    return b.resolve(p, key, task_name) if b.resolve is not None else int(_get(getattr(p, method), key))


def scaled_params(p: Any, method: str, factor: float, task_name: str) -> Any:
    """``p`` with ``method``'s budget keys multiplied by ``factor``, as the section takes them
    (``Budget.rounded``: e.g. GAIL's generator steps in whole adversarial rounds)."""
    b = _budget(method)
    section = getattr(p, method)
    for key in b.keys:
        scaled = b.rounded(key, resolved_budget(p, method, key, task_name) * factor, section)
        section = replace_path(section, key, scaled)
    return dataclasses.replace(p, **{method: section})


def task_budgets(p: Any, task_name: str) -> Any:
    """``p`` with the task's ``budgets.factor_per_task`` applied to each named method's budget keys
    (as ``scaled_params``) and the table emptied, so applying it twice is applying it once: every
    fit goes through it (``fit_method``), and the curves stage applies it first so that its
    factor 1 is the task's budget."""
    factors = p.budgets.factor_per_task.get(task_name, {})
    for method, factor in sorted(factors.items()):
        p = scaled_params(p, method, factor, task_name)
    return dataclasses.replace(p, budgets=dataclasses.replace(p.budgets, factor_per_task={}))


def budget(p: Any, method: str, task_name: str) -> int:
    """The curve's x value for params ``p``: the first budget key, resolved."""
    return resolved_budget(p, method, _budget(method).keys[0], task_name)
