"""Synthetic random-walk demos for tests that need training data but not a simulator."""

import numpy as np

from nodeil.data.demos import Demo
from nodeil.data.segment import make_splits


def random_walk_demos(task, n: int, T: int, cuts: tuple[int, int]):
    """``n`` seeded random-walk demos of ``T`` steps, three skills split at ``cuts``, and 2 splits."""
    rng = np.random.default_rng(0)
    demos = []
    for i in range(n):
        x = np.cumsum(rng.normal(scale=0.01, size=(T + 1, task.state_dim)), axis=0)
        u = rng.normal(scale=0.1, size=(T, 8))
        demos.append(Demo(seed=i, states=x, actions=u))
    bounds = [[(0, cuts[0]), (cuts[0], cuts[1]), (cuts[1], T)] for _ in demos]
    return demos, bounds, make_splits(n, 2, 0.67, 0.25, 0)
