"""Each baseline's training budget: which params keys it is, and that budget scaled by a factor.

The learning curves (nodeil.curves) scale a method's budget by ``curves.factors``; a profile's
``budgets.factor_per_task`` scales it per task, where a task's curve flattened later. Both go
through ``scaled_params``. This module imports nothing else of nodeil, so the method registry
(which applies the per-task factors to every fit) and the curves (which fit through the
registry) can both import it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

#: each method's budget: the keys of its params section scaled together by the factor; the
#: first is the curve's x-axis
BUDGET_KEYS: dict[str, tuple[str, ...]] = {
    "bc": ("optim.iterations",),
    "bco": ("explore_steps", "alpha_steps"),
    "gail": ("total_timesteps",),
    "gp_il": ("control_iterations", "n_points"),
}


def _get(obj: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def _replace(obj: Any, dotted: str, value: Any) -> Any:
    head, _, rest = dotted.partition(".")
    return dataclasses.replace(obj, **{head: _replace(getattr(obj, head), rest, value) if rest else value})


def resolved_budget(p: Any, method: str, key: str, task_name: str) -> int:
    """The value of one budget key as the method's fit uses it (GP-IL's control_iterations 0 means
    the Control-NODE's own iterations for the task)."""
    value = int(_get(getattr(p, method), key))
    if method == "gp_il" and key == "control_iterations" and value == 0:
        value = p.control.for_task(task_name).optim.iterations
    return value


def scaled_params(p: Any, method: str, factor: float, task_name: str) -> Any:
    """``p`` with ``method``'s budget keys multiplied by ``factor`` (rounded, at least 1; GAIL's
    generator steps to whole adversarial rounds of ``gen_train_timesteps``)."""
    if method not in BUDGET_KEYS:
        raise KeyError(f"method {method!r} has no learning-curve budget; allowed: {', '.join(sorted(BUDGET_KEYS))}")
    section = getattr(p, method)
    for key in BUDGET_KEYS[method]:
        value = resolved_budget(p, method, key, task_name) * factor
        if method == "gail" and key == "total_timesteps":
            rounds = section.gen_train_timesteps
            new = max(1, int(round(value / rounds))) * rounds
        elif method == "gp_il" and key == "n_points":
            new = max(2, int(round(value)))  # a GP needs two points
        else:
            new = max(1, int(round(value)))
        section = _replace(section, key, new)
    return dataclasses.replace(p, **{method: section})


def task_budgets(p: Any, task_name: str) -> Any:
    """``p`` with the task's ``budgets.factor_per_task`` applied to each named method's budget keys
    (as ``scaled_params``) and the table emptied, so applying it twice is applying it once: every
    fit goes through it (``nodeil.methods.fit_method``), and the curves stage applies it first so
    that its factor 1 is the task's budget."""
    factors = p.budgets.factor_per_task.get(task_name, {})
    for method, factor in sorted(factors.items()):
        p = scaled_params(p, method, factor, task_name)
    return dataclasses.replace(p, budgets=dataclasses.replace(p.budgets, factor_per_task={}))


def budget(p: Any, method: str, task_name: str) -> int:
    """The curve's x value for params ``p``: the first budget key, resolved."""
    return resolved_budget(p, method, BUDGET_KEYS[method][0], task_name)


