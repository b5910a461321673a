"""The ManiSkill3 envs of our tasks; importing this package registers their env ids with gymnasium.

Why the envs live apart from the task adapters (nodeil.tasks): an env class subclasses ManiSkill's
and so needs mani_skill and SAPIEN imported (~3 s), while most pipeline stages (segment,
dynamics, control, the baselines that never simulate, report) use a task only for its state
layout, skills, goals and metrics' names. ``Task.make_env`` imports this package when an env is
actually made. The dependency runs one way: an env module imports its task module's constants
(``nodeil.envs.<task>`` -> ``nodeil.tasks.<task>``), a task module never imports its env at
import time (tests/test_structure.py checks that nodeil.tasks stays free of the simulator).

Every module here except ``tools`` (shared building blocks) and ``fast_pose`` holds one task's
env(s). Importing the package also installs ``fast_pose``: ManiSkill's pose arithmetic through a
bit-for-bit identical numpy path, about a quarter of a CPU env step's time saved.
"""

import importlib
import pkgutil

_HELPERS = {"tools", "fast_pose"}
for _mod in sorted(m.name for m in pkgutil.iter_modules(__path__)):
    if _mod not in _HELPERS and not _mod.startswith("_"):
        importlib.import_module(f"nodeil.envs.{_mod}")

from nodeil.envs import fast_pose  # noqa: E402  (after the envs: it patches the mani_skill modules they loaded)

fast_pose.install()
