"""The task registry's contract, for every task it holds (a new task is tested the moment it
registers): its state layout, its goals on numpy and torch alike, the simulator state it reads,
seeding, and its state-feedback expert's action."""

import numpy as np
import pytest
import torch

from nodeil.experts.feedback import expert_action, feedback_tasks
from nodeil.tasks import ACTION_DIM, get_task, task_names
from nodeil.tasks.base import Task

TASKS = task_names()


@pytest.fixture(scope="module", params=TASKS)
def task_env(request):
    task = get_task(request.param)
    env = task.make_env("pd_ee_pose", 50)
    yield task, env
    env.close()


@pytest.mark.parametrize("name", TASKS)
def test_layout_and_goals_on_numpy_and_torch(name):
    task = get_task(name)
    assert isinstance(task, Task) and task.name == name and task.skills
    assert task.state_dim == sum(dim for _, dim, _ in task.state_layout())
    covered = np.zeros(task.state_dim, bool)
    for part, dim, kind in task.state_layout():
        s = task.part_slice(part)
        assert s.stop - s.start == dim and kind in ("pose", "pos", "twist", "scalar")
        assert not covered[s].any()  # parts do not overlap
        covered[s] = True
    assert covered.all()
    rng = np.random.default_rng(0)
    x = rng.normal(size=(7, task.state_dim))
    for k in range(len(task.skills)):
        g_np = task.goal(x, k)
        g_t = task.goal(torch.from_numpy(x), k)
        assert g_np.shape == (7, task.goal_dim) and isinstance(g_t, torch.Tensor)
        np.testing.assert_allclose(g_t.numpy(), g_np, rtol=1e-12, atol=1e-12)  # pure arithmetic: one value
        np.testing.assert_allclose(task.goal(x[3], k), g_np[3], rtol=1e-12, atol=1e-12)  # batched = one by one


def test_same_seed_same_state_and_a_reachable_expert(task_env):
    task, env = task_env
    env.reset(seed=11)
    x = task.state(env)
    env.reset(seed=12)
    other = task.state(env)
    env.reset(seed=11)
    again = task.state(env)
    assert x.shape == (task.state_dim,) and np.isfinite(x).all()
    np.testing.assert_array_equal(again, x)
    assert not np.array_equal(other, x)  # the seed draws the initial state
    m = task.metrics(env)
    assert set(m) >= {"success", "translation_error_m", "rotation_error_deg"} and m["success"] in (0.0, 1.0)
    if task.name in feedback_tasks():
        u = expert_action(task, x)
        assert u.shape == (ACTION_DIM,) and np.isfinite(u).all()
        env.step(task.env_action(env, u))  # the env takes the expert's raw TCP-pose action
        assert np.isfinite(task.state(env)).all()
