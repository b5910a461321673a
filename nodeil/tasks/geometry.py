"""Small quaternion / frame helpers shared by the task adapters (numpy, wxyz quaternions)."""

from __future__ import annotations

import numpy as np
import torch
from mani_skill.utils.geometry.rotation_conversions import (
    matrix_to_euler_angles,
    quaternion_to_matrix,
)


def align_quat_sign(q: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Flip each quaternion (..., 4) so that its dot product with ``reference`` is >= 0.

    Why: q and -q are the same rotation; learning needs one continuous representative. A fixed
    reference (rather than "w >= 0") avoids erratic flips when w ~ 0, as with a downward gripper.
    """
    q = np.asarray(q, dtype=np.float64)
    sign = np.where((q * reference).sum(-1, keepdims=True) < 0, -1.0, 1.0)
    return q * sign


def normalize_quat(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q / np.clip(np.linalg.norm(q, axis=-1, keepdims=True), 1e-9, None)


def quat_angle_deg(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Geodesic angle (degrees) between unit quaternions (..., 4)."""
    d = np.abs((normalize_quat(q1) * normalize_quat(q2)).sum(-1))
    return np.degrees(2.0 * np.arccos(np.clip(d, 0.0, 1.0)))


def quat_to_euler_xyz(q: np.ndarray) -> np.ndarray:
    """wxyz quaternion (4,) -> Euler angles in the convention ManiSkill's pd_ee_pose expects ("XYZ")."""
    m = quaternion_to_matrix(torch.as_tensor(normalize_quat(q), dtype=torch.float64))
    return matrix_to_euler_angles(m, "XYZ").numpy()
