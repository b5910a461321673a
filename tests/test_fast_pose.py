"""nodeil.envs.fast_pose gives ManiSkill's pose arithmetic the same bits, faster.

Oracle: ManiSkill's own functions, called side by side on the same inputs (uninstall / install),
compared bit for bit (the int view of the floats, so -0.0 against +0.0 would fail too)."""

import numpy as np
import pytest
import torch

import nodeil.envs  # noqa: F401  (registers the envs and installs fast_pose)
from nodeil.envs import fast_pose


def _bits(t: torch.Tensor) -> np.ndarray:
    a = t.detach().numpy()
    return a.view(np.int32 if a.dtype == np.float32 else np.int64)


@pytest.fixture
def both():
    """Call ``fn`` with ManiSkill's code, then with ours; fast_pose is left installed."""
    def run(fn):
        fast_pose.uninstall()
        try:
            theirs = fn()
        finally:
            fast_pose.install()
        return theirs, fn()
    return run


def _quats(rng, n, dtype):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[0] = [0.0, 1.0, 0.0, 0.0]   # zero real part: signed zeros in the products
    q[1] = [-0.5, 0.5, -0.5, 0.5]  # negative real part: standardize flips it
    return torch.tensor(q, dtype=dtype)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_quaternion_functions_bit_identical(both, dtype):
    from mani_skill.utils.geometry import rotation_conversions as rc

    rng = np.random.default_rng(0)
    a, b = _quats(rng, 6, dtype), _quats(rng, 6, dtype)
    p = torch.tensor(rng.normal(size=(6, 3)), dtype=dtype)
    p[2] = 0.0
    for fn in (lambda: rc.quaternion_raw_multiply(a, b), lambda: rc.quaternion_raw_multiply(a[:1], b),
               lambda: rc.quaternion_multiply(a, b), lambda: rc.quaternion_apply(a, p),
               lambda: rc.quaternion_apply(a[0], p[0])):
        theirs, ours = both(fn)
        assert ours.dtype == theirs.dtype and ours.shape == theirs.shape
        np.testing.assert_array_equal(_bits(ours), _bits(theirs))


def test_pose_mul_and_inv_bit_identical(both):
    import sapien
    from mani_skill.utils.structs.pose import Pose

    rng = np.random.default_rng(1)
    x = Pose.create_from_pq(torch.tensor(rng.normal(size=(4, 3)), dtype=torch.float32), _quats(rng, 4, torch.float32))
    y = Pose.create_from_pq(torch.tensor(rng.normal(size=(4, 3)), dtype=torch.float32), _quats(rng, 4, torch.float32))
    one = Pose.create_from_pq(torch.tensor([[0.1, -0.2, 0.3]]), _quats(rng, 2, torch.float32)[1:])
    cases = (lambda: x * y, lambda: x.inv(), lambda: (x * y.inv()).inv(),
             lambda: one * x,  # broadcast: ManiSkill's path
             lambda: x[:1] * sapien.Pose([0.0, 0.0, 0.05], [0.0, 1.0, 0.0, 0.0]))  # a sapien.Pose: ManiSkill's path
    for fn in cases:
        theirs, ours = both(fn)
        np.testing.assert_array_equal(_bits(ours.raw_pose), _bits(theirs.raw_pose))


def test_gradients_take_maniskill_path():
    from mani_skill.utils.geometry import rotation_conversions as rc

    a = torch.tensor([[0.5, 0.5, 0.5, 0.5]], requires_grad=True)
    out = rc.quaternion_apply(a, torch.tensor([[1.0, 0.0, 0.0]]))
    out.sum().backward()
    assert a.grad is not None and torch.isfinite(a.grad).all()


def test_install_is_idempotent_and_reversible():
    from mani_skill.utils.geometry import rotation_conversions as rc
    from mani_skill.utils.structs.pose import Pose

    assert fast_pose.installed() and rc.quaternion_apply is fast_pose.quaternion_apply
    fast_pose.install()
    fast_pose.uninstall()
    try:
        assert rc.quaternion_apply is not fast_pose.quaternion_apply and Pose.__mul__ is not fast_pose.pose_mul
    finally:
        fast_pose.install()
    assert Pose.__mul__ is fast_pose.pose_mul and Pose.inv is fast_pose.pose_inv


def test_peg_insertion_episode_states_identical(both):
    """A Peg Insertion episode, same seed and same commanded TCP targets: every state equal to the bit."""
    from nodeil.tasks import get_task
    from nodeil.tasks.base import POLICY_CONTROL_MODE

    task = get_task("peg_insertion")
    env = task.make_env(POLICY_CONTROL_MODE, 60)

    def episode():
        env.reset(seed=3)
        x0 = task.state(env)
        tcp = x0[:7].copy()
        states = []
        for k in range(25):  # descend towards the peg while opening, then closing, the gripper
            target = np.concatenate([task.normalize_pos(tcp[:3] + [0.0, 0.0, -0.004 * k]), tcp[3:7],
                                     [1.0 if k < 15 else -1.0]])
            env.step(task.env_action(env, target))
            states.append(task.state(env))
        return torch.tensor(np.stack(states)), task.metrics(env)

    try:
        (theirs, m_theirs), (ours, m_ours) = both(episode)
    finally:
        env.close()
    np.testing.assert_array_equal(_bits(ours), _bits(theirs))
    assert m_ours == m_theirs
