"""Task adapters; importing this package registers every task (and its ManiSkill env).

Every module in this package except ``base`` and ``geometry``-style helpers registers its task
with ``@register_task``; they are imported here so that a new task is one new file.
"""

import importlib
import pkgutil

from nodeil.tasks.base import ACTION_DIM, Task, get_task, task_names

_HELPERS = {"base", "geometry", "tools"}
for _mod in sorted(m.name for m in pkgutil.iter_modules(__path__)):
    if _mod not in _HELPERS and not _mod.startswith("_"):
        importlib.import_module(f"nodeil.tasks.{_mod}")

__all__ = ["ACTION_DIM", "Task", "get_task", "task_names"]
