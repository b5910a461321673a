"""Method registry: every imitation method the pipeline can fit and evaluate, one record each.

A method is one module of this package that defines ``METHOD`` (a ``nodeil.methods.base.Method``):
its params section (``config``, a dataclass), how to fit it (``fit(task, demos, bounds, splits,
params, seed, out) -> FitResult``: one model per split, its files under ``out``), how to load one
split's trained model as a ``Policy``, its learning-curve ``Budget`` and its label in the tables.
The registry finds the modules by that attribute, so a new method is its module plus its params
section: the schema takes the section from the record (``method_sections``), the baseline stage
(the task x method matrix over ``baseline.methods``), evaluate, the sweep, the learning curves and
the report all go through this table, and contract tests are parametrized over ``method_names()``.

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

from nodeil.methods.base import Budget, FitResult, Method, Policy

__all__ = ["Budget", "FitResult", "Method", "Policy", "artifact_map", "budget", "budget_methods", "fit_method",
           "get_method", "labels", "load_policy", "method_names", "method_sections", "scaled_params", "task_budgets"]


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
    return found


def method_names() -> list[str]:
    return sorted(_registry())


def get_method(name: str) -> Method:
    methods = _registry()
    if name not in methods:
        raise KeyError(f"unknown method {name!r}; allowed: {', '.join(method_names())}")
    return methods[name]


def method_sections() -> dict[str, type]:
    """{section name: dataclass} of every method that has its own params section (the schema's method part)."""
    return {name: m.config for name, m in sorted(_registry().items()) if m.config is not None}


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
    p = task_budgets(p, task.name)
    out.mkdir(parents=True, exist_ok=True)
    return m.fit(task, demos, bounds, splits, p, seed, out)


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


def _replace(obj: Any, dotted: str, value: Any) -> Any:
    head, _, rest = dotted.partition(".")
    return dataclasses.replace(obj, **{head: _replace(getattr(obj, head), rest, value) if rest else value})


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
        section = _replace(section, key, b.rounded(key, resolved_budget(p, method, key, task_name) * factor, section))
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
