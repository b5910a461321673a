"""Scripted privileged expert for Beaker Filling, acting in pd_ee_pose through the task's own action map.

Three phases, all as absolute TCP-pose targets u = (normalised position, wxyz quaternion, gripper
closed): carry the upright cup along a straight minimum-jerk path to the pre-pour pose (lip above
the beaker axis); tilt it about the lip (world x axis) to the pouring angle, again with a
minimum-jerk angle profile; hold until the particles are in and at rest. Minimum-jerk profiles
start and end with zero velocity and acceleration, so the spheres do not slosh out of the cup.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import sapien

from nodeil.tasks.base import Task
from nodeil.tasks.geometry import slerp

CARRY_STEPS = 40  # 2 s at 20 Hz
POUR_STEPS = 35
MAX_HOLD_STEPS = 60
#: the hold ends once every sphere has been slower than CALM_SPEED for CALM_STEPS steps in a row:
#: a pile still shifts now and then (single-step speed spikes of 0.07-0.09 m/s were measured a
#: few steps after all speeds had been under the 0.05 m/s success threshold), so one calm step
#: is not enough
CALM_SPEED = 0.01
CALM_STEPS = 3
#: steps held after that, so that the open-loop pd_ee_pose replay (whose spheres fall along other,
#: chaotic paths) also ends with them settled
EXTRA_HOLD_STEPS = 12
GRIPPER_CLOSED = -1.0


def min_jerk(s: float) -> float:
    """0 -> 1 with zero velocity and acceleration at both ends (s in [0, 1])."""
    s = float(np.clip(s, 0.0, 1.0))
    return s**3 * (10 - 15 * s + 6 * s**2)


def _step(task: Task, env: Any, pose: sapien.Pose) -> None:
    u = np.concatenate([task.normalize_pos(np.asarray(pose.p)), np.asarray(pose.q), [GRIPPER_CLOSED]])
    env.step(task.env_action(env, u))


def pour_into_beaker(task: Task, env: Any, seed: int) -> bool:
    """Run one expert episode from ``seed`` on ``env`` (pd_ee_pose); True if the task succeeded."""
    from nodeil.envs.beaker_filling import prepour_and_pour_tcp, tilt_about_lip
    from nodeil.tasks.beaker_filling import POUR_ANGLE_DEG

    env.reset(seed=seed)
    base = env.unwrapped
    start = base.agent.tcp.pose.sp
    pre, _, lip = prepour_and_pour_tcp(np.asarray(base.beaker.pose.sp.p[:2]))
    for t in range(1, CARRY_STEPS + 1):
        s = min_jerk(t / CARRY_STEPS)
        _step(task, env, sapien.Pose(p=(1 - s) * np.asarray(start.p) + s * np.asarray(pre.p),
                                     q=slerp(start.q, pre.q, s)))
    for t in range(1, POUR_STEPS + 1):
        _step(task, env, tilt_about_lip(pre, lip, np.radians(POUR_ANGLE_DEG) * min_jerk(t / POUR_STEPS)))
    end = tilt_about_lip(pre, lip, np.radians(POUR_ANGLE_DEG))
    calm, settled_at = 0, None
    for t in range(MAX_HOLD_STEPS):
        _step(task, env, end)
        calm = calm + 1 if base.particle_speeds().max() < CALM_SPEED else 0
        if settled_at is None and calm >= CALM_STEPS:
            settled_at = t
        if settled_at is not None and t - settled_at >= EXTRA_HOLD_STEPS:
            break
    return bool(task.metrics(env)["success"])
