"""The bounded step every state-feedback expert (nodeil.experts.<task>_feedback) acts through.

Apart from nodeil.experts.feedback on purpose: that module finds the feedback experts (it imports
them by scanning this package), so they must not import it back.
"""

from __future__ import annotations

import numpy as np

from nodeil.tasks.base import Task


def step_towards(task: Task, x: np.ndarray, p_target: np.ndarray, q_target: np.ndarray, gripper: float,
                 max_pos_step: float, max_rot_step: float) -> np.ndarray:
    """u (8,): a TCP target at most ``max_pos_step`` (m) / ``max_rot_step`` (rad) from x's TCP pose,
    on the way to (p_target, q_target wxyz); the position normalised as every action is."""
    from nodeil.tasks.geometry import align_quat_sign, slerp

    tcp = x[task.part_slice("tcp_pose")]
    delta = np.asarray(p_target, float) - tcp[:3]
    n = float(np.linalg.norm(delta))
    p = tcp[:3] + (delta * (max_pos_step / n) if n > max_pos_step else delta)
    q0 = tcp[3:7]
    q1 = align_quat_sign(np.asarray(q_target, float), q0)
    ang = 2.0 * float(np.arccos(np.clip(abs(np.dot(q0, q1)), -1.0, 1.0)))
    q = slerp(q0, q1, min(1.0, max_rot_step / ang)) if ang > 1e-9 else q1
    q = align_quat_sign(q, task.quat_refs["action"] if "action" in task.quat_refs else task.quat_refs["tcp_pose"])
    return np.concatenate([task.normalize_pos(p), q, [1.0 if gripper >= 0 else -1.0]])
