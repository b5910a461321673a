"""Small quaternion / frame helpers shared by the task adapters (numpy, wxyz quaternions).

Pure numpy on purpose: the task adapters import this module, and most pipeline stages (segment,
dynamics, control, ...) use a task without a simulator; importing mani_skill for its rotation
conversions cost each of them ~3 s. The conversions below reproduce
``mani_skill.utils.geometry.rotation_conversions`` (PyTorch3D's) formula for formula, clipping and
sign choices included, to an ulp or two (torch's sqrt and asin are not libm's; tests/test_geometry.py
checks them against ManiSkill's).
"""

from __future__ import annotations

import numpy as np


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
    return matrix_to_euler_xyz(quat_to_mat(q))


def matrix_to_euler_xyz(m: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> intrinsic Euler angles "XYZ" (..., 3), R = Rx(a) Ry(b) Rz(c).

    As ``matrix_to_euler_angles(m, "XYZ")``: b = asin(m02 clipped to +-(1 - 1e-8)), so |b| stays
    1.4e-4 rad short of 90 deg; a = atan2(-m12, m22) and c = atan2(-m01, m00), with no special case
    at gimbal lock."""
    m = np.asarray(m, dtype=np.float64)
    pitch = np.arcsin(np.clip(m[..., 0, 2], -1.0 + 1e-8, 1.0 - 1e-8))
    return np.stack([np.arctan2(-m[..., 1, 2], m[..., 2, 2]), pitch, np.arctan2(-m[..., 0, 1], m[..., 0, 0])], -1)


def slerp(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    """Spherical interpolation between unit wxyz quaternions, s in [0, 1] (shortest arc)."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    if np.dot(q0, q1) < 0:
        q1 = -q1
    ang = float(np.arccos(np.clip(np.dot(q0, q1), -1.0, 1.0)))
    if ang < 1e-6:
        return normalize_quat(q1)
    return (np.sin((1 - s) * ang) * q0 + np.sin(s * ang) * q1) / np.sin(ang)


def slerp_unit(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    """``slerp`` renormalised to a unit quaternion, and a linear blend where the arc is under ~1.8 deg
    (cos > 0.9995), where slerp's 1 / sin(angle) loses precision: the scripted planners' interpolation."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    if np.dot(q0, q1) < 0:
        q1 = -q1
    d = float(np.clip(np.dot(q0, q1), -1.0, 1.0))
    if d > 0.9995:
        q = q0 + s * (q1 - q0)
    else:
        th = np.arccos(d)
        q = (np.sin((1 - s) * th) * q0 + np.sin(s * th) * q1) / np.sin(th)
    return q / np.linalg.norm(q)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of wxyz quaternions (..., 4)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, float), -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


def rotation_quat(rotvec: np.ndarray) -> np.ndarray:
    """The unit wxyz quaternion of the rotation by |rotvec| radians about rotvec's direction (identity at 0)."""
    rotvec = np.asarray(rotvec, float)
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    # sin(a/2)/a -> 1/2 as a -> 0: the series avoids 0/0 at the identity
    scale = np.where(angle > 1e-8, np.sin(angle / 2) / np.maximum(angle, 1e-12), 0.5 - angle**2 / 48)
    return np.concatenate([np.cos(angle / 2), rotvec * scale], -1)


def quat_conj(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by unit wxyz quaternions q (..., 4)."""
    v = np.asarray(v, float)
    qv = np.concatenate([np.zeros((*v.shape[:-1], 1)), v], -1)
    return quat_mul(quat_mul(q, qv), quat_conj(q))[..., 1:]


def quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> unit wxyz quaternions (..., 4).

    As ``matrix_to_quaternion``: 2|w|, 2|x|, 2|y|, 2|z| are the square roots of 1 +- the diagonal
    entries; of the four candidates, each derived from one of them, the one whose component is the
    largest is taken (the first on ties), then negated where w < 0 (w = 0 is left as it is)."""
    m = np.asarray(m, dtype=np.float64)
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = np.moveaxis(m.reshape(m.shape[:-2] + (9,)), -1, 0)
    s = np.stack([1.0 + m00 + m11 + m22, 1.0 + m00 - m11 - m22, 1.0 - m00 + m11 - m22,
                  1.0 - m00 - m11 + m22], -1)
    q_abs = np.where(s > 0, np.sqrt(np.maximum(s, 0.0)), 0.0)
    by_rijk = np.stack([
        np.stack([q_abs[..., 0] ** 2, m21 - m12, m02 - m20, m10 - m01], -1),
        np.stack([m21 - m12, q_abs[..., 1] ** 2, m10 + m01, m02 + m20], -1),
        np.stack([m02 - m20, m10 + m01, q_abs[..., 2] ** 2, m12 + m21], -1),
        np.stack([m10 - m01, m20 + m02, m21 + m12, q_abs[..., 3] ** 2], -1),
    ], -2)
    candidates = by_rijk / (2.0 * np.maximum(q_abs[..., None], 0.1))
    best = np.argmax(q_abs, axis=-1)
    q = np.take_along_axis(candidates, best[..., None, None], axis=-2)[..., 0, :]
    return np.where(q[..., 0:1] < 0, -q, q)


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """wxyz quaternions (..., 4) (normalised first) -> rotation matrices (..., 3, 3)."""
    q = normalize_quat(q)
    r, i, j, k = np.moveaxis(q, -1, 0)
    two_s = 2.0 / (q * q).sum(-1)
    o = np.stack([1 - two_s * (j * j + k * k), two_s * (i * j - k * r), two_s * (i * k + j * r),
                  two_s * (i * j + k * r), 1 - two_s * (i * i + k * k), two_s * (j * k - i * r),
                  two_s * (i * k - j * r), two_s * (j * k + i * r), 1 - two_s * (i * i + j * j)], -1)
    return o.reshape(q.shape[:-1] + (3, 3))
