"""Privileged motion-planned expert for Kits Assembling (mplib, via ManiSkill's Panda planner).

Plan: screw-motion to a pre-grasp above the piece's long arm, descend, close the gripper across the
arm, lift, carry to a pre-place pose above the slot with the slot's yaw (re-aligned from the
observed piece pose, which absorbs in-hand slip), lower the piece into the pocket and open the gripper,
so the last state shows the piece released in its slot.
"""

from __future__ import annotations

import numpy as np
import sapien

from nodeil.experts.mplib_planner import reset_with_planner
from nodeil.tasks.kits_assembling import PIECE_HALF_HEIGHT

#: grasp this far below the piece's top face: fingertips stay above the pocket walls once placed
GRASP_BELOW_TOP = 0.015
APPROACH = 0.05  # pre-grasp / pre-place height above the grasp / place pose
RELEASE_ABOVE = 0.002  # let go this high above the pocket floor (m): the piece drops the rest
N_CORRECTIONS = 1
REFINE_STEPS = 3


def _lifted(pose: sapien.Pose, dz: float) -> sapien.Pose:
    return sapien.Pose(np.asarray(pose.p) + np.array([0.0, 0.0, dz]), pose.q)


def solve_kits_assembling(env, seed: int) -> bool:
    base, planner = reset_with_planner(env, seed, joint_limit=0.9)
    try:
        piece = base.piece.pose.sp
        rot = piece.to_transformation_matrix()[:3, :3]
        # close across the long arm (the piece's y axis); of its two signs take the one nearer the
        # TCP's current closing axis, so the wrist turns at most 90 degrees (45 over the spawn yaw range)
        tcp_closing = base.agent.tcp.pose.to_transformation_matrix()[0, :3, 1].cpu().numpy()
        closing = rot[:, 1] if float(rot[:, 1] @ tcp_closing) >= 0 else -rot[:, 1]
        center = np.asarray(piece.p) + np.array([0.0, 0.0, PIECE_HALF_HEIGHT - GRASP_BELOW_TOP])
        grasp_pose = base.agent.build_grasp_pose(np.array([0.0, 0.0, -1.0]), closing, center)

        for target in (_lifted(grasp_pose, APPROACH), grasp_pose):
            if planner.move_to_pose_with_screw(target) == -1:
                return False
        planner.close_gripper()

        def place_pose() -> sapien.Pose:
            # TCP pose that puts the piece (as it sits in the hand now) onto the slot frame
            tcp = base.agent.tcp.pose.sp
            return base.slot_pose.sp * base.piece.pose.sp.inv() * tcp

        # no separate lift: the screw path rises linearly over the whole carry, so the piece clears
        # the board's 20 mm edge long before it gets there; saves ~20 control steps
        pre_place = _lifted(place_pose(), APPROACH)
        for _ in range(1 + N_CORRECTIONS):
            if planner.move_to_pose_with_screw(pre_place, refine_steps=REFINE_STEPS) == -1:
                return False
            pre_place = _lifted(place_pose(), APPROACH)
        # the joint-position PD lags the planned path; the extra steps at its end let the piece settle
        # onto the slot's X-Y before it is let go
        if planner.move_to_pose_with_screw(_lifted(place_pose(), RELEASE_ABOVE), refine_steps=REFINE_STEPS) == -1:
            return False
        # no retreat afterwards: open fingers no longer grasp the piece, and the episode stays short
        planner.open_gripper()
        return bool(base.evaluate()["success"][0])
    finally:
        planner.close()
