"""Synthetic random-walk demos for tests that need training data but not a simulator."""

import numpy as np

from nodeil.data.demos import Demo
from nodeil.data.segment import make_splits


def random_walk_demos(task, n: int, T: int, cuts: tuple[int, ...]):
    """``n`` seeded random-walk demos of ``T`` steps, one skill per task skill split at ``cuts``
    (len(task.skills) - 1 increasing step indices), and 2 splits."""
    if len(cuts) != len(task.skills) - 1:
        raise ValueError(f"{task.name} has {len(task.skills)} skills: give {len(task.skills) - 1} cuts, not {cuts}")
    rng = np.random.default_rng(0)
    demos = []
    for i in range(n):
        x = np.cumsum(rng.normal(scale=0.01, size=(T + 1, task.state_dim)), axis=0)
        u = rng.normal(scale=0.1, size=(T, 8))
        demos.append(Demo(seed=i, states=x, actions=u))
    edges = [0, *cuts, T]
    bounds = [[(edges[k], edges[k + 1]) for k in range(len(edges) - 1)] for _ in demos]
    return demos, bounds, make_splits(n, 2, 0.67, 0.25, 0)
