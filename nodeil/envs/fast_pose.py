"""Bit-for-bit faster pose arithmetic for ManiSkill's CPU envs (one env, a batch of 1).

ManiSkill's ``Pose`` arithmetic (``mani_skill.utils.structs.pose`` over
``mani_skill.utils.geometry.rotation_conversions``) is written for batched GPU tensors. Our envs
run on the CPU with one row per tensor, so each of its dozens of small torch ops per pose product
pays torch's per-call overhead. Profiled on a Peg Insertion rollout (GAIL, 1144 steps), the
``pd_ee_pose`` controller and the task's pose properties multiply ~10 poses per env step, and the
physics step itself (``sapien.pysapien.step``) is 6 % of the step's CPU time.

``install()`` swaps ``quaternion_raw_multiply``, ``quaternion_apply``, ``Pose.__mul__`` and
``Pose.inv`` for versions that run the same float operations, in the same order, on numpy views of
the same memory, whenever every input is a CPU tensor of one floating dtype that needs no gradient
(and, for poses, two ``Pose`` objects of equal batch size); anything else goes to ManiSkill's own
code. Elementwise IEEE multiply, add, subtract and negate round the same in numpy and torch, so the
results are identical to the bit: tests/test_fast_pose.py checks it (signed zeros included) and
that demos and rollouts are unchanged; ``python benchmarks/bench_fast_pose.py`` measures the gain.
"""

from __future__ import annotations

import sys

import numpy as np
import torch

_ORIGINAL: dict[str, object] = {}
_FLOATS = (torch.float32, torch.float64)


def _numpy_ok(*tensors) -> bool:
    first = tensors[0]
    return all(isinstance(t, torch.Tensor) and t.device.type == "cpu" and not t.requires_grad
               and t.dtype == first.dtype and t.dtype in _FLOATS and t.dim() > 0 for t in tensors)


def _raw_multiply_np(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # ManiSkill's quaternion_raw_multiply, term for term and in its evaluation order
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), np.result_type(a, b))
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def _apply_np(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    # ManiSkill's quaternion_apply: the point as a pure quaternion (real part +0.0), q * p * q^-1
    as_quat = np.concatenate((np.zeros(p.shape[:-1] + (1,), p.dtype), p), -1)
    inverse = q * np.array([1, -1, -1, -1], q.dtype)
    return _raw_multiply_np(_raw_multiply_np(q, as_quat), inverse)[..., 1:]


def quaternion_raw_multiply(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    if _numpy_ok(a, b):
        return torch.from_numpy(_raw_multiply_np(a.numpy(), b.numpy()))
    return _ORIGINAL["quaternion_raw_multiply"](a, b)  # type: ignore[operator]


def quaternion_apply(quaternion: torch.Tensor, point: torch.Tensor) -> torch.Tensor:
    if _numpy_ok(quaternion, point) and point.shape[-1] == 3:
        return torch.from_numpy(_apply_np(quaternion.numpy(), point.numpy()))
    return _ORIGINAL["quaternion_apply"](quaternion, point)  # type: ignore[operator]


def _pose_ok(*poses) -> bool:
    # ManiSkill's Pose class, held at install(): an import per call cost a lookup in the hot path
    pose_cls = _ORIGINAL.get("pose_cls")
    return (all(type(p) is pose_cls for p in poses) and _numpy_ok(*(p.raw_pose for p in poses))
            and all(p.raw_pose.shape == poses[0].raw_pose.shape and p.raw_pose.dim() == 2 for p in poses))


def pose_mul(self, other):
    """``Pose.__mul__``: q = standardize(q1 q2), p = p1 + q1 p2 q1^-1, as ManiSkill computes them."""
    if _pose_ok(self, other):
        a, b = self.raw_pose.numpy(), other.raw_pose.numpy()
        q = _raw_multiply_np(a[:, 3:], b[:, 3:])
        q = np.where(q[..., 0:1] < 0, -q, q)  # standardize_quaternion
        p = a[:, :3] + _apply_np(a[:, 3:], b[:, :3])
        return type(self)(raw_pose=torch.from_numpy(np.hstack([p, q])))
    return _ORIGINAL["pose_mul"](self, other)  # type: ignore[operator]


def pose_inv(self):
    """``Pose.inv``: the conjugate quaternion, and the position -p rotated by it."""
    if _pose_ok(self):
        raw = self.raw_pose.numpy()
        inverted = raw.copy()
        inverted[..., 4:] = -inverted[..., 4:]
        inverted[..., :3] = _apply_np(inverted[..., 3:], -raw[..., :3])
        return type(self)(raw_pose=torch.from_numpy(inverted))
    return _ORIGINAL["pose_inv"](self)  # type: ignore[operator]


def install() -> None:
    """Route ManiSkill's hot pose arithmetic through the numpy path (idempotent).

    ``quaternion_multiply`` calls the quaternion functions through their module; ``Pose`` and the
    ``pd_ee_pose`` controller hold ``quaternion_apply`` by name, so every loaded ``mani_skill`` module
    that holds an original is pointed at ours (nodeil.envs calls this after importing the envs)."""
    from mani_skill.utils.geometry import rotation_conversions as rc
    from mani_skill.utils.structs.pose import Pose

    if _ORIGINAL:
        return
    _ORIGINAL.update(quaternion_raw_multiply=rc.quaternion_raw_multiply, quaternion_apply=rc.quaternion_apply,
                     pose_mul=Pose.__mul__, pose_inv=Pose.inv, pose_cls=Pose)
    _rebind({rc.quaternion_raw_multiply: quaternion_raw_multiply, rc.quaternion_apply: quaternion_apply})
    Pose.__mul__, Pose.inv = pose_mul, pose_inv  # type: ignore[method-assign]


def uninstall() -> None:
    """Put ManiSkill's own code back (the tests and the benchmark compare the two side by side)."""
    from mani_skill.utils.structs.pose import Pose

    if not _ORIGINAL:
        return
    _rebind({quaternion_raw_multiply: _ORIGINAL["quaternion_raw_multiply"],
             quaternion_apply: _ORIGINAL["quaternion_apply"]})
    Pose.__mul__, Pose.inv = _ORIGINAL["pose_mul"], _ORIGINAL["pose_inv"]  # type: ignore[method-assign]
    _ORIGINAL.clear()


def installed() -> bool:
    return bool(_ORIGINAL)


def _rebind(replace: dict) -> None:
    """In every loaded mani_skill module, rebind each quaternion function bound to a key of ``replace``."""
    for name, module in list(sys.modules.items()):
        if module is None or not (name == "mani_skill" or name.startswith("mani_skill.")):
            continue
        for attr in ("quaternion_raw_multiply", "quaternion_apply"):
            current = getattr(module, attr, None)
            if current is not None and current in replace:
                setattr(module, attr, replace[current])
