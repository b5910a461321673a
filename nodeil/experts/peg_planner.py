"""Privileged motion-planned expert for Peg Insertion (mplib, via ManiSkill's Panda planner).

Plan: screw-motion to a pre-grasp above the peg's tail, descend, close the gripper, carry the
peg to a pre-insertion pose in front of the hole (re-aligned three times from the observed peg
pose, which absorbs in-hand slip), then push it in along the hole axis.
"""

from __future__ import annotations

import numpy as np
import sapien
from mani_skill.examples.motionplanning.base_motionplanner.utils import (
    compute_grasp_info_by_obb,
    get_actor_obb,
)

from nodeil.experts.mplib_planner import reset_with_planner

FINGER_DEPTH = 0.025


def solve_peg_insertion(env, seed: int) -> bool:
    base, planner = reset_with_planner(env, seed, joint_limit=0.75)
    try:
        half_length = float(base.peg_half_sizes[0, 0])
        closing_axis = base.agent.tcp.pose.to_transformation_matrix()[0, :3, 1].cpu().numpy()
        grasp = compute_grasp_info_by_obb(get_actor_obb(base.peg), approaching=np.array([0, 0, -1]),
                                          target_closing=closing_axis, depth=FINGER_DEPTH)
        grasp_pose = base.agent.build_grasp_pose(np.array([0, 0, -1]), grasp["closing"], grasp["center"])
        # grasp behind the peg's centre so the head sticks out far enough to enter the hole
        grasp_pose = grasp_pose * sapien.Pose([-max(0.05, half_length / 2 + 0.01), 0, 0])
        peg_start = base.peg.pose

        for target in (grasp_pose * sapien.Pose([0, 0, -0.05]), grasp_pose):
            if planner.move_to_pose_with_screw(target) == -1:
                return False
        planner.close_gripper()

        insert_pose = base.goal_pose * peg_start.inv() * grasp_pose
        standoff = sapien.Pose([-0.01 - half_length, 0, 0])
        pre_insert = insert_pose * standoff
        if planner.move_to_pose_with_screw(pre_insert) == -1:
            return False
        for _ in range(3):
            correction = base.goal_pose * standoff * base.peg.pose.inv()
            pre_insert = correction * pre_insert
            if planner.move_to_pose_with_screw(pre_insert) == -1:
                return False
        if planner.move_to_pose_with_screw(insert_pose * sapien.Pose([0.05, 0, 0])) == -1:
            return False
        return bool(base.evaluate()["success"][0])
    finally:
        planner.close()
