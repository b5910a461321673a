"""Task adapters; importing this package registers every task (not its ManiSkill env: nodeil.envs).

Every module in this package except ``base`` and ``geometry``-style helpers registers its task
with ``@register_task``; they are imported here so that a new task is one new file here (plus its
env in nodeil.envs). Nothing here imports mani_skill or SAPIEN at import time: most stages use a
task without a simulator (tests/test_structure.py keeps it so).
"""

import importlib
import pkgutil

from nodeil.tasks.base import ACTION_DIM, Task, get_task, task_names

_HELPERS = {"base", "geometry"}
for _mod in sorted(m.name for m in pkgutil.iter_modules(__path__)):
    if _mod not in _HELPERS and not _mod.startswith("_"):
        importlib.import_module(f"nodeil.tasks.{_mod}")

__all__ = ["ACTION_DIM", "Task", "get_task", "task_names"]
