"""Task adapters; importing this package registers every task (and its ManiSkill env)."""

from nodeil.tasks import peg_insertion  # noqa: F401
from nodeil.tasks.base import ACTION_DIM, Task, get_task, task_names

__all__ = ["ACTION_DIM", "Task", "get_task", "task_names"]
