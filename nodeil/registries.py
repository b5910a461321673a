"""The names params.yaml holds, checked against the registries: tasks, methods, learning-curve budgets.

``nodeil.config`` is the schema every module imports, so it cannot import the registries (they
import its sections); these checks live one level up and run at every stage's start
(``nodeil.stage.begin``), right after the schema's, before any work.
"""

from __future__ import annotations

from pathlib import Path

from nodeil.config import Params, ParamsError, load_params


def check_names(p: Params) -> Params:
    """Raise ParamsError naming the key and the allowed names for any unknown task or method; ``p`` back."""
    from nodeil.budgets import BUDGET_KEYS
    from nodeil.methods import method_names
    from nodeil.tasks import task_names

    if not p.base.tasks:
        raise ParamsError("base.tasks: the task list is empty; allowed tasks: " + ", ".join(task_names()))
    for i, t in enumerate(p.base.tasks):
        if t not in task_names():
            raise ParamsError(f"base.tasks[{i}]: unknown task {t!r}; allowed tasks: {', '.join(task_names())}")
    for i, t in enumerate(p.ablate.tasks):
        if t not in p.base.tasks:
            raise ParamsError(f"ablate.tasks[{i}]: {t!r} is not in base.tasks; allowed: {', '.join(p.base.tasks)}")
    for key, methods in (("evaluate.methods", p.evaluate.methods), ("sweep.methods", p.sweep.methods)):
        if not methods:
            raise ParamsError(f"{key}: the method list is empty; allowed: " + ", ".join(method_names()))
        for i, m in enumerate(methods):
            if m not in method_names():
                raise ParamsError(f"{key}[{i}]: unknown method {m!r}; allowed: {', '.join(method_names())}")
    for i, m in enumerate(p.videos.methods):  # the videos stage films episodes the evaluate stage ran
        if m not in p.evaluate.methods:
            raise ParamsError(f"videos.methods[{i}]: {m!r} is not evaluated; allowed (evaluate.methods): "
                              f"{', '.join(p.evaluate.methods)}")
    for key in ("action_weight_per_task", "iterations_per_task", "switch_oversample_per_task"):
        for t in getattr(p.control, key):
            if t not in task_names():
                raise ParamsError(f"control.{key}: unknown task {t!r}; allowed tasks: {', '.join(task_names())}")
    for t, per_method in p.budgets.factor_per_task.items():
        if t not in task_names():
            raise ParamsError(f"budgets.factor_per_task: unknown task {t!r}; allowed tasks: {', '.join(task_names())}")
        for m in per_method:
            if m not in BUDGET_KEYS:
                raise ParamsError(f"budgets.factor_per_task.{t}: {m!r} has no budget to scale; allowed: "
                                  f"{', '.join(sorted(BUDGET_KEYS))}")
    if not p.curves.methods:
        raise ParamsError("curves.methods: the method list is empty; allowed: " + ", ".join(sorted(BUDGET_KEYS)))
    for i, m in enumerate(p.curves.methods):
        if m not in BUDGET_KEYS:
            raise ParamsError(f"curves.methods[{i}]: {m!r} has no learning-curve budget; allowed: "
                              f"{', '.join(sorted(BUDGET_KEYS))}")
    return p


def load_checked(path: str | Path = "params.yaml") -> Params:
    """``load_params`` (the schema) and ``check_names`` (the registries): what a stage runs on."""
    return check_names(load_params(path))
