"""The time-scripted privileged planners (``expert.source: planner``), keyed by task name.

Each planner imports its task's geometry, so they live here rather than behind a ``Task`` method:
a task module importing its planner, which imports the task module back, was an import circle.
A planner runs on an env in ``task.planner_control_mode`` from ``seed`` and returns its success.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from nodeil.tasks.base import Task


def _peg_insertion(task: Task, env: Any, seed: int) -> bool:
    from nodeil.experts.peg_planner import solve_peg_insertion

    return solve_peg_insertion(env, seed)


def _kits_assembling(task: Task, env: Any, seed: int) -> bool:
    from nodeil.experts.kits_expert import solve_kits_assembling

    return solve_kits_assembling(env, seed)


def _beaker_filling(task: Task, env: Any, seed: int) -> bool:
    from nodeil.experts.beaker_expert import pour_into_beaker

    return pour_into_beaker(task, env, seed)


def _excavating(task: Task, env: Any, seed: int) -> bool:
    from nodeil.experts.excavating_expert import solve_excavating

    return solve_excavating(task, env, seed)


def _hanging(task: Task, env: Any, seed: int) -> bool:
    from nodeil.experts.hanging_expert import solve_hanging

    return solve_hanging(task, env, seed)


PLANNERS: dict[str, Callable[[Task, Any, int], bool]] = {
    "peg_insertion": _peg_insertion, "kits_assembling": _kits_assembling, "beaker_filling": _beaker_filling,
    "excavating": _excavating, "hanging": _hanging,
}


def run_planner(task: Task, env: Any, seed: int) -> bool:
    """Run ``task``'s privileged planner on ``env`` (in ``task.planner_control_mode``); True on success."""
    if task.name not in PLANNERS:
        raise KeyError(f"task {task.name!r} has no time-scripted planner (expert.source: planner); tasks with one: "
                       f"{', '.join(sorted(PLANNERS))}; use expert.source: feedback or rl")
    return bool(PLANNERS[task.name](task, env, seed))
