"""nodeil.tasks.geometry's numpy rotation conversions against ManiSkill's (PyTorch3D's) torch ones,
which they replace: an oracle test on random rotations plus the edge cases (identity, 180 deg
turns, where w = 0 and the quaternion's sign is a choice; pitch at and near +-90 deg, where the
"XYZ" Euler angles lock and ManiSkill clips the pitch's sine).

The two agree to an ulp or two, not bit for bit: torch's sqrt and asin are not libm's."""

import numpy as np
import pytest
import torch
from mani_skill.utils.geometry import rotation_conversions as rc

from nodeil.tasks.geometry import (
    matrix_to_euler_xyz,
    normalize_quat,
    quat_from_matrix,
    quat_to_euler_xyz,
    quat_to_mat,
    rotation_quat,
)

ATOL = 1e-9


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _axis_angle_quat(axis, angle: float) -> np.ndarray:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


def _quats() -> np.ndarray:
    """(N, 4) wxyz quaternions, not normalised: random ones (both signs of w) plus the edge cases."""
    rng = np.random.default_rng(0)
    q = [rng.normal(size=(400, 4)), rng.normal(size=(100, 4)) * rng.uniform(0.1, 10.0, size=(100, 1))]
    edge = [[1.0, 0.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.0],  # identity, both signs
            [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0],  # 180 deg about x, y, z
            [0.0, -1.0, 0.0, 0.0], [0.0, 1.0, 1.0, 0.0], [0.0, 1.0, -2.0, 3.0]]  # 180 deg about other axes
    edge += [_axis_angle_quat([0, 1, 0], s * np.pi / 2) for s in (1, -1)]  # pitch exactly +-90 deg
    edge += [_axis_angle_quat([0, 1, 0], s * (np.pi / 2 - d)) for s in (1, -1) for d in (1e-4, 1e-7, 1e-10)]
    edge += [_axis_angle_quat(rng.normal(size=3), np.pi - d) for d in (0.0, 1e-9, 1e-6)]  # near-180 deg turns
    return np.concatenate([*q, np.array(edge)])


def _matrices() -> np.ndarray:
    """(N, 3, 3) rotation matrices: from the quaternions above (through ManiSkill's conversion) and
    built exactly as Rx Ry Rz, with the pitch at +-90 deg (m02 = +-1: gimbal lock) and the 180 deg
    turns about the axes (diagonal matrices)."""
    q = normalize_quat(_quats())
    ms = list(rc.quaternion_to_matrix(torch.as_tensor(q)).numpy())
    rng = np.random.default_rng(1)
    for b in (np.pi / 2, -np.pi / 2):
        for a, c in rng.uniform(-np.pi, np.pi, size=(20, 2)):
            ms.append(_rx(a) @ _ry(b) @ _rz(c))
    ms += [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    ms += [_rx(np.pi), _ry(np.pi), _rz(np.pi), _rx(np.pi) @ _rz(np.pi / 3)]
    return np.stack(ms)


def test_quat_to_mat_matches_maniskill():
    q = _quats()
    ref = rc.quaternion_to_matrix(torch.as_tensor(normalize_quat(q))).numpy()
    np.testing.assert_allclose(quat_to_mat(q), ref, rtol=0, atol=ATOL)
    np.testing.assert_allclose(quat_to_mat(q[3]), ref[3], rtol=0, atol=ATOL)  # one quaternion, shape (4,)


def test_matrix_to_euler_xyz_matches_maniskill():
    m = _matrices()
    ref = rc.matrix_to_euler_angles(torch.as_tensor(m), "XYZ").numpy()
    np.testing.assert_allclose(matrix_to_euler_xyz(m), ref, rtol=0, atol=ATOL)
    # at gimbal lock the pitch is clipped as ManiSkill clips it: 1.4e-4 rad short of 90 deg
    locked = np.abs(m[:, 0, 2]) == 1.0
    assert locked.sum() >= 40
    np.testing.assert_allclose(np.abs(matrix_to_euler_xyz(m[locked])[:, 1]), np.arcsin(1.0 - 1e-8), rtol=0, atol=ATOL)


def test_quat_to_euler_xyz_matches_maniskill_one_at_a_time():
    """As Task.env_action calls it: one quaternion (4,), normalised first."""
    for q in _quats():
        ref = rc.matrix_to_euler_angles(rc.quaternion_to_matrix(torch.as_tensor(normalize_quat(q))), "XYZ").numpy()
        np.testing.assert_allclose(quat_to_euler_xyz(q), ref, rtol=0, atol=ATOL)


def test_euler_xyz_is_intrinsic_x_then_y_then_z():
    """What pd_ee_pose expects: R = Rx(a) Ry(b) Rz(c) (away from the lock, the angles come back)."""
    rng = np.random.default_rng(2)
    for a, b, c in rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi], size=(50, 3)):
        np.testing.assert_allclose(matrix_to_euler_xyz(_rx(a) @ _ry(b) @ _rz(c)), [a, b, c], rtol=0, atol=ATOL)


def test_quat_from_matrix_matches_maniskill_sign_included():
    m = _matrices()
    ref = rc.matrix_to_quaternion(torch.as_tensor(m)).numpy()
    q = quat_from_matrix(m)
    np.testing.assert_allclose(q, ref, rtol=0, atol=ATOL)  # not only up to sign: the same representative
    assert (q[:, 0] >= 0).all()
    for k in (0, len(m) - 1):  # one matrix, shape (3, 3)
        np.testing.assert_allclose(quat_from_matrix(m[k]), ref[k], rtol=0, atol=ATOL)


@pytest.mark.parametrize("axis", [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -2, 3]])
def test_180_degree_turns_keep_maniskills_representative(axis):
    """w = 0: ManiSkill's standardisation (flip where w < 0) leaves the sign as the candidate has it."""
    m = quat_to_mat(_axis_angle_quat(axis, np.pi))
    ref = rc.matrix_to_quaternion(torch.as_tensor(m)).numpy()
    np.testing.assert_allclose(quat_from_matrix(m), ref, rtol=0, atol=ATOL)
    np.testing.assert_allclose(quat_to_mat(quat_from_matrix(m)), m, rtol=0, atol=1e-12)


def test_rotation_quat_matches_maniskills_axis_angle_conversion():
    rng = np.random.default_rng(5)
    rotvecs = np.concatenate([rng.normal(0.0, 0.5, (200, 3)), rng.normal(0.0, 1e-9, (5, 3)), np.zeros((1, 3))])
    ours = rotation_quat(rotvecs)
    theirs = rc.axis_angle_to_quaternion(torch.as_tensor(rotvecs)).numpy()
    np.testing.assert_allclose(ours, theirs, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(ours, axis=-1), 1.0, atol=1e-12)
    # a quarter turn about z takes x to y
    q = rotation_quat(np.array([0.0, 0.0, np.pi / 2]))
    np.testing.assert_allclose(quat_to_mat(q) @ np.array([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-12)
