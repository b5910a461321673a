"""State-feedback experts: u_t = expert_action(task, x_t), run directly in the policies' action space.

Why: imitation needs demos whose action is a function of the state the policy sees. A
time-scripted planner (timed refinement moves; targets far ahead of a lagging pd_ee_pose TCP)
is not, and the learned skills could not redo their own training demos (issue 11). A feedback
expert reads nothing but the state vector x: its phase comes from x, and its target stays a
clipped step from the current TCP, so the lead of the command over where the TCP gets stays
small and ``same state -> same action`` holds by construction
(tests/test_feedback_{peg,kits,beaker,excavating,hanging}.py:
``test_action_is_a_function_of_the_state_alone``).

Episodes are recorded as they run (pd_ee_pose, the policy's control mode): the stored states
are the ones the expert acted on, the stored actions the ones it sent. No relabelling, no replay.

A task's expert is one module here, ``<name>_feedback.py``, that names its task (``TASK``, the
task class, from the task module whose rules and geometry it imports) and defines
``expert_action(task, x)`` (its steps: nodeil.experts.steps). This module finds them by scanning
the package (``feedback_expert``), so a new task's expert is one new file; none of them imports
this module back, and no task module imports an expert.
"""

from __future__ import annotations

import functools
import importlib
import pkgutil
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from nodeil.tasks.base import POLICY_CONTROL_MODE, Episode, Task
from nodeil.tasks.geometry import quat_mul, rotation_quat

#: the suffix of every state-feedback expert's module in this package
MODULE_SUFFIX = "_feedback"


@functools.cache
def _experts() -> dict[str, ModuleType]:
    """{task name: its expert module}: every ``*_feedback`` module of this package, by its ``TASK``."""
    package = __name__.rpartition(".")[0]
    found: dict[str, ModuleType] = {}
    for info in sorted(pkgutil.iter_modules([str(Path(__file__).parent)]), key=lambda m: m.name):
        if not info.name.endswith(MODULE_SUFFIX):
            continue
        module = importlib.import_module(f"{package}.{info.name}")
        task_cls = getattr(module, "TASK", None)
        if not (isinstance(task_cls, type) and issubclass(task_cls, Task)):
            raise TypeError(f"{module.__name__}.TASK must be the task class whose expert it is (nodeil.tasks.<task>), "
                            f"not {task_cls!r}")
        if task_cls.name in found:
            raise ValueError(f"task {task_cls.name!r} has two state-feedback experts: {found[task_cls.name].__name__} "
                             f"and {module.__name__}")
        found[task_cls.name] = module
    return found


def feedback_tasks() -> list[str]:
    """The names of the tasks that have a state-feedback expert."""
    return sorted(_experts())


def feedback_expert(task: Task) -> ModuleType:
    """The module of ``task``'s state-feedback expert (its ``expert_action(task, x)``)."""
    experts = _experts()
    if task.name not in experts:
        raise NotImplementedError(f"task {task.name!r} has no state-feedback expert; use expert.source=planner")
    return experts[task.name]


def expert_action(task: Task, x: np.ndarray) -> np.ndarray:
    """The state-feedback expert (expert.source = feedback): u (8,) as a function of x alone."""
    return feedback_expert(task).expert_action(task, x)


def run_feedback_episode(task: Task, env: Any, seed: int, max_steps: int, action_noise: float = 0.0,
                         tail_steps: int = 0, rotation_noise: float = 0.0) -> Episode:
    """One expert episode from ``seed`` on a pd_ee_pose ``env``; ends at the first success (as a
    rollout does) or after ``max_steps``.

    ``tail_steps`` > 0: the expert acts on for that many steps past the first success, and the
    episode counts as a success only if it still is at the end. Tasks whose last skill is a
    release need this: the success comes one step after the gripper opens, so without a tail the
    release skill would be a single step, too short to segment or to learn.

    ``action_noise`` > 0 (m): the *executed* TCP target is the expert's plus Gaussian noise of that
    std per axis, while the *recorded* action stays the expert's own (DART, Laskey et al. 2017):
    the demos then visit the states just off the nominal path, labelled with how the expert steers
    back, which is what a closed-loop imitator needs once it drifts. ``rotation_noise`` > 0 (degrees)
    does the same for the target's orientation: a world-frame rotation whose rotation vector has
    that std per axis, drawn after the position's noise (so 0 leaves every draw, and every demo,
    as it was). Seeded by ``seed``."""
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    x = task.state(env)
    states, actions = [x], []
    m = task.metrics(env)
    tail_left = None
    for _ in range(max_steps + tail_steps):
        u = expert_action(task, x)
        executed = u
        if action_noise > 0:
            executed = u.copy()
            executed[:3] = task.normalize_pos(task.denormalize_pos(u[:3]) + rng.normal(0.0, action_noise, 3))
        if rotation_noise > 0:
            executed = executed.copy()
            executed[3:7] = quat_mul(rotation_quat(rng.normal(0.0, np.deg2rad(rotation_noise), 3)), u[3:7])
        info = env.step(task.env_action(env, executed))[-1]
        x = task.state(env)
        states.append(x)
        actions.append(u)
        m = task.metrics(env, info)
        if tail_left is None and m["success"]:
            tail_left = tail_steps
        if tail_left is not None:
            if tail_left == 0:
                break
            tail_left -= 1
        elif len(actions) >= max_steps:
            break
    return Episode(seed=seed, states=np.stack(states), actions=np.stack(actions) if actions else np.zeros((0, 8)),
                   success=bool(m["success"]), metrics=m)


def action_lead_mm(task: Task, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """(T,) distance (mm) between each commanded TCP position and the TCP position reached one step later."""
    tcp_next = states[1:, task.part_slice("tcp_pose")][:, :3]
    return 1000.0 * np.linalg.norm(task.denormalize_pos(actions[:, :3]) - tcp_next, axis=-1)


def make_feedback_env(task: Task, max_episode_steps: int) -> Any:
    return task.make_env(POLICY_CONTROL_MODE, max_episode_steps)
