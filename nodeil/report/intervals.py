"""The success-rate interval every table and figure of the report uses (its own module so that the
tables and the figures both import it without importing each other)."""

from __future__ import annotations

import math

#: the two-sided 95 % normal quantile
Z95 = 1.959964


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a success rate ``k / n`` (95 % at the default ``z``).

    Unlike p ± z·sqrt(p(1-p)/n) it stays inside [0, 1] and does not shrink to a point at k = 0 or
    k = n: 10 successes of 10 episodes is [0.72, 1.00], not certainty. No episodes, no rate: n = 0
    raises."""
    if n <= 0:
        raise ValueError(f"a success rate needs episodes: n={n}")
    if not 0 <= k <= n:
        raise ValueError(f"{k} successes of {n} episodes")
    p, zz = k / n, z * z
    centre = (p + zz / (2 * n)) / (1 + zz / n)
    half = z * math.sqrt(p * (1 - p) / n + zz / (4 * n * n)) / (1 + zz / n)
    # at k = 0 and k = n the bound is exactly 0 / 1; floating point would leave it 1e-17 off
    return (0.0 if k == 0 else centre - half, 1.0 if k == n else centre + half)
