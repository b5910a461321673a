"""Shared building blocks for tasks whose tool is fixed to the robot's hand (no grasping).

PhysX has no "weld" in ManiSkill's API, but a D6 drive whose linear ranges are limited to
[0, 0], plus a stiff slerp drive for the rotation, is a fixed joint: the tool then follows the
hand rigidly while still colliding with the scene (it pushes particles, a kinematic actor moved
by set_pose would tunnel through them). Measured with raw SAPIEN: a 0.2 m lever on a locked drive
stays at its pose under gravity; but in Excavating the zero twist/cone limits let the scoop spin
freely, hence the slerp drive. A very light tool pressed into a jammed granular bed still makes
the joint yield (14 mm at 500 kg/m^3): give the tool a realistic mass.
"""

from __future__ import annotations

from typing import Any

import sapien

#: slerp drive that holds the attached tool's orientation (N m / rad, N m s / rad)
ROTATION_STIFFNESS = 1e6
ROTATION_DAMPING = 1e3


def attach_rigidly(scene: Any, parent: Any, pose_in_parent: sapien.Pose, child: Any,
                   pose_in_child: sapien.Pose | None = None) -> Any:
    """Fix ``child`` (a ManiSkill Actor) to ``parent`` (an Actor or Link, e.g. the Panda hand link).

    ``pose_in_parent`` is where the child's ``pose_in_child`` frame sits in the parent's frame.
    Call from ``_load_scene`` after building both; set the child's initial pose consistently in
    ``_initialize_episode`` (the joint corrects a mismatch by force, which shakes the scene).
    Returns the ManiSkill Drive.
    """
    drive = scene.create_drive(parent, pose_in_parent, child, pose_in_child or sapien.Pose())
    for physx_drive in drive._objs:  # ManiSkill's struct exposes only x/y/z limits: lock all six on the raw joints
        for axis in ("x", "y", "z"):
            getattr(physx_drive, f"set_limit_{axis}")(0.0, 0.0)
        physx_drive.set_limit_twist(0.0, 0.0)
        physx_drive.set_limit_cone(0.0, 0.0)
        # measured (sapien 3.0.3, Excavating's scoop on the Panda hand): the zero twist/cone limits
        # leave the rotation free (the tool spun 100 deg in 2 s), so a stiff slerp drive to the
        # identity holds the orientation (error < 0.05 deg over the same 2 s)
        physx_drive.set_drive_property_slerp(ROTATION_STIFFNESS, ROTATION_DAMPING)
        physx_drive.set_drive_target(sapien.Pose())
    return drive
