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


def slerp(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    """Spherical interpolation between unit wxyz quaternions, s in [0, 1] (shortest arc)."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    if np.dot(q0, q1) < 0:
        q1 = -q1
    ang = float(np.arccos(np.clip(np.dot(q0, q1), -1.0, 1.0)))
    if ang < 1e-6:
        return normalize_quat(q1)
    return (np.sin((1 - s) * ang) * q0 + np.sin(s * ang) * q1) / np.sin(ang)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of wxyz quaternions (..., 4)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, float), -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


def quat_conj(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by unit wxyz quaternions q (..., 4)."""
    v = np.asarray(v, float)
    qv = np.concatenate([np.zeros((*v.shape[:-1], 1)), v], -1)
    return quat_mul(quat_mul(q, qv), quat_conj(q))[..., 1:]


def quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix -> unit wxyz quaternion."""
    from mani_skill.utils.geometry.rotation_conversions import matrix_to_quaternion

    return matrix_to_quaternion(torch.as_tensor(np.asarray(m, float))).numpy()


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    return quaternion_to_matrix(torch.as_tensor(normalize_quat(q), dtype=torch.float64)).numpy()
