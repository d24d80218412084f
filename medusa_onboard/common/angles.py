"""Angle helpers shared by the estimators and controllers.

All angles are radians. Headings follow the NED convention: 0 = north, pi/2 = east,
positive clockwise seen from above.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

TWO_PI = 2.0 * math.pi


def wrap_pi(a: float) -> float:
    """Wrap an angle to the interval [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


def sat(x: float, limit: float = 1.0) -> float:
    """Symmetric saturation: clip ``x`` to [-limit, limit]."""
    return limit if x > limit else -limit if x < -limit else x


def circular_mean(angles: Iterable[float]) -> float:
    """Circular mean of angles (radians); result in [-pi, pi)."""
    s = c = 0.0
    for a in angles:
        s += math.sin(a)
        c += math.cos(a)
    if s == 0.0 and c == 0.0:
        raise ValueError("circular mean of an empty or balanced set of angles is undefined")
    return wrap_pi(math.atan2(s, c))
