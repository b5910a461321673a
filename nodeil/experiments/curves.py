"""Baselines' learning curves: closed-loop success against each method's training budget.

A Table II number is only as good as the budget behind it: a baseline stopped early loses for
want of training, not for being worse. Each curve point retrains one method on one split's train
demos with its profile budget scaled by a factor (``curves.factors``), then rolls the policy out
from validation initial states that no split tests on: fresh environment seeds from a range the
demos stage never draws from, kept where the task's state-feedback expert succeeds (the test
episodes are expert-solved seeds too, so both come from one distribution). Factor 1 is the
profile's own budget, and its point is no refit: it is the baseline stage's own model of that
split, the one Table II tests. When a larger budget still gains more than ``curves.rise_tolerance`` over
it, or no budget succeeds at all (the curve has not started), nothing shows that the profile's
budget sufficed and its Table II cell is "budget-limited" (``budget_verdict``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nodeil.methods import fit_method, get_method


def budget_verdict(factors: list[float], success: list[float], tolerance: float) -> str:
    """What a curve says of the profile's budget (factor 1):

    - ``"flat"``: no budget above it gains more than ``tolerance``, and it does succeed somewhere;
    - ``"rising"``: a budget above the profile's beats it by more than ``tolerance``;
    - ``"no success"``: no point succeeds more than ``tolerance``: the curve has not started rising,
      so nothing shows that the budget sufficed (a baseline at 0 may need 100x, not 2x);
    - ``"untested"``: no point above factor 1, so nothing says the curve flattened.

    Every verdict but "flat" marks the profile's Table II cell budget-limited."""
    f = np.asarray(factors, float)
    s = np.asarray(success, float)
    if len(f) != len(s):
        raise ValueError(f"{len(f)} factors but {len(s)} success rates")
    at_one = s[np.isclose(f, 1.0)]
    above = s[f > 1.0 + 1e-9]
    if not len(at_one):
        raise ValueError(f"factors {factors} lack the profile's own budget (1.0)")
    if not len(above):
        return "untested"
    # success rates are k / n: 0.8 - 0.7 is 0.10000000000000009 and 0.9 - 0.8 is 0.09999999999999998,
    # so one more episode in ten must not be "rising" on one curve and "flat" on another
    eps = 1e-9
    if above.max() - at_one[0] > tolerance + eps:
        return "rising"
    if s.max() <= tolerance + eps:
        return "no success"
    return "flat"


def budget_limited(factors: list[float], success: list[float], tolerance: float) -> bool:
    """Whether the curve leaves the profile's budget budget-limited (``budget_verdict`` is not "flat")."""
    return budget_verdict(factors, success, tolerance) != "flat"


def fit_point(method: str, task_name: str, demos: list, bounds: list, split: dict, p: Any, seed: int,
              out) -> tuple[dict[str, str], dict[str, float]]:
    """One refit curve point, as one job: fit ``method`` on ``split``'s train demos with params ``p``;
    (its artifacts as strings, the fit's metrics). The fit sees one split, so its policy is member 0."""
    from nodeil.tasks import get_task

    fit = fit_method(method, get_task(task_name), demos, bounds, [split], p, seed, out)
    return {k: str(v) for k, v in fit.artifacts.items()}, fit.metrics


def summarize_curve(method: str, factors: list[float], budgets: list[int], success: list[float],
                    fit_metrics: list[dict[str, float]], tolerance: float) -> dict[str, Any]:
    """The curves.json record of one method. Factor 1's fit metrics are the baseline stage's (the
    Table II model: its objective is over every split it fitted), the others' the refit's."""
    b = get_method(method).budget  # keys, unit and training objective (lower is better), plotted beside success
    if b is None:
        raise KeyError(f"method {method!r} has no learning-curve budget (its record's budget is None)")
    objective = b.objective
    points = [{"factor": f, "budget": b, "success_rate": s, "objective": float(m.get(objective, float("nan"))),
               "train_seconds": float(m.get("train_seconds", float("nan"))),
               "model": "table2" if np.isclose(f, 1.0) else "refit"}
              for f, b, s, m in sorted(zip(factors, budgets, success, fit_metrics))]
    at_one = next(pt for pt in points if np.isclose(pt["factor"], 1.0))
    verdict = budget_verdict(factors, success, tolerance)
    return {"budget_key": b.keys[0], "unit": b.unit, "objective": objective,
            "profile_budget": at_one["budget"], "profile_success_rate": at_one["success_rate"],
            "best_success_rate": max(pt["success_rate"] for pt in points),
            "verdict": verdict, "budget_limited": verdict != "flat", "points": points}
