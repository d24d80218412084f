"""The formation frame placed on the local NED frame (the ground station's views, no I/O).

The formation frame (:mod:`medusa_onboard.guidance.slots`): origin at the leaders'
midpoint, x along the formation heading ``psi`` [rad, NED, clockwise from north], y to
starboard [m]. A point ``q`` of it is at ``mid + R(psi) q`` in the local frame (x north,
y east [m]).
"""

from __future__ import annotations

import math


def to_ned(mid: tuple[float, float], psi: float, q: tuple[float, float]) -> tuple[float, float]:
    """``mid + R(psi) q`` [m, x north, y east] (see the module docstring)."""
    c, s = math.cos(psi), math.sin(psi)
    return mid[0] + c * q[0] - s * q[1], mid[1] + s * q[0] + c * q[1]
