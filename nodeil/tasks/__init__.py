"""Task adapters; importing this package registers every task (not its ManiSkill env: nodeil.envs).

Every module in this package except ``base`` and ``geometry``-style helpers registers its task
with ``@register_task``; they are imported here so that a new task is one new file here (plus its
env in nodeil.envs and its state-feedback expert in nodeil.experts, which import it, never the
reverse: docs/development.md, "A task"). Nothing here imports mani_skill or SAPIEN at import time:
most stages use a task without a simulator (tests/test_structure.py keeps it so).
"""

import importlib
import pkgutil
from typing import Any

from nodeil.tasks.base import ACTION_DIM, TASK_CLASSES, Task

_HELPERS = {"base", "geometry"}
for _mod in sorted(m.name for m in pkgutil.iter_modules(__path__)):
    if _mod not in _HELPERS and not _mod.startswith("_"):
        importlib.import_module(f"nodeil.tasks.{_mod}")



def task_names() -> list[str]:
    return sorted(TASK_CLASSES)


def get_task(name: str, **kwargs: Any) -> Task:
    if name not in TASK_CLASSES:
        raise KeyError(f"unknown task {name!r}; known tasks: {sorted(TASK_CLASSES)}")
    return TASK_CLASSES[name](**kwargs)


__all__ = ["ACTION_DIM", "Task", "get_task", "task_names"]
