"""The reset + mplib planner set-up every motion-planned expert (Peg Insertion, Kits Assembling) shares."""

from __future__ import annotations

from typing import Any

from mani_skill.examples.motionplanning.panda.motionplanner import PandaArmMotionPlanningSolver


def reset_with_planner(env: Any, seed: int, joint_limit: float) -> tuple[Any, PandaArmMotionPlanningSolver]:
    """Reset ``env`` (pd_joint_pos) from ``seed``; return its unwrapped env and a headless Panda planner
    whose joint velocity and acceleration limits are ``joint_limit`` (fractions of the robot's)."""
    env.reset(seed=seed)
    base = env.unwrapped
    assert base.control_mode == "pd_joint_pos", base.control_mode
    planner = PandaArmMotionPlanningSolver(
        env, debug=False, vis=False, base_pose=base.agent.robot.pose,
        visualize_target_grasp_pose=False, print_env_info=False,
        joint_vel_limits=joint_limit, joint_acc_limits=joint_limit,
    )
    return base, planner
