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


def covariance_to_ned(psi: float, cov: tuple[float, float, float]
                      ) -> tuple[float, float, float]:
    """A covariance (sxx, sxy, syy) [m^2] of the formation frame as (nn, ne, ee) [m^2] of
    the local frame: ``R(psi) C R(psi)'``, the rotation of :func:`to_ned`."""
    c, s = math.cos(psi), math.sin(psi)
    sxx, sxy, syy = cov
    nn = c * c * sxx - 2.0 * c * s * sxy + s * s * syy
    ne = c * s * (sxx - syy) + (c * c - s * s) * sxy
    ee = s * s * sxx + 2.0 * c * s * sxy + c * c * syy
    return nn, ne, ee


def ellipse_axes(cov: tuple[float, float, float], k: float = 1.0
                 ) -> tuple[float, float, float] | None:
    """The ``k``-sigma ellipse of a covariance (nn, ne, ee) [m^2] of the local frame:
    (semi-major [m], semi-minor [m], the major axis's direction [rad, NED, clockwise from
    north, in (-pi/2, pi/2]]); None when it is not finite or not positive semi-definite."""
    a, b, c = cov
    if not all(math.isfinite(v) for v in cov) or a < 0 or c < 0:
        return None
    r = math.hypot(0.5 * (a - c), b)
    lam1, lam2 = 0.5 * (a + c) + r, 0.5 * (a + c) - r
    if lam2 < -1e-9 * max(lam1, 1e-12):
        return None
    angle = 0.5 * math.atan2(2.0 * b, a - c)
    return k * math.sqrt(lam1), k * math.sqrt(max(lam2, 0.0)), angle
