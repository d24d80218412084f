"""The follower's position from two ranges and the known leader geometry, with its sigma.

Formation frame (:mod:`medusa_onboard.estimation.joint`): origin at the leaders' midpoint,
x along the formation heading, y to starboard [m]; the port leader at ``(0, -d/2)``, the
starboard one at ``(0, +d/2)``. Ranges ``z2`` (port) and ``z3`` (starboard) [m] give
``qy = (z2^2 - z3^2) / (2 d)`` and ``|qx| = sqrt(z2^2 - (qy + d/2)^2)``; the follower is
taken behind the baseline (``qx <= 0``), where it belongs (the ranges cannot tell it from
the mirror in front). The 1-sigma [m] is that of the worst axis of ``J diag(s2^2, s3^2) J'``,
``J`` the Jacobian of ``(qx, qy)`` in ``(z2, z3)``, ``s2``, ``s3`` the ranges' sigmas: it
grows without bound towards the baseline, where ``|qx|`` is badly conditioned. Slant
ranges (under water) with their vertical offsets ``dz2``, ``dz3`` [m] are first projected
to the horizontal (:func:`~medusa_onboard.estimation.slant.horizontal`, their sigmas with
:func:`~medusa_onboard.estimation.slant.horizontal_sigma`); ``dz = 0`` leaves them as they
are. :func:`trilateration_covariance` gives that matrix itself. Pure.
"""

from __future__ import annotations

import math

from medusa_onboard.estimation.slant import horizontal, horizontal_sigma


def trilaterate(
    z2: float, z3: float, d: float, s2: float = math.nan, s3: float = math.nan,
    dz2: float = 0.0, dz3: float = 0.0, s_dz: float = 0.0,
) -> tuple[float, float, float] | None:
    """``(qx, qy, sigma)`` [m] behind the baseline from the ranges ``z2``, ``z3`` [m] with
    sigmas ``s2``, ``s3`` [m] (nan sigma when either is not finite; an inconsistent pair,
    closer to each other than ``d`` allows, is put on the baseline); slant ranges with the
    vertical offsets ``dz2``, ``dz3`` [m] known to ``s_dz`` [m] are projected first; None
    for a range or offset that is not finite or ``d <= 0``."""
    if not all(math.isfinite(v) for v in (z2, z3, dz2, dz3)) or d <= 0:
        return None
    s2, s3 = horizontal_sigma(z2, dz2, s2, s_dz), horizontal_sigma(z3, dz3, s3, s_dz)
    z2, z3 = horizontal(z2, dz2), horizontal(z3, dz3)
    qy = (z2 * z2 - z3 * z3) / (2.0 * d)
    u = qy + 0.5 * d
    qx = -math.sqrt(max(0.0, z2 * z2 - u * u))
    if not (math.isfinite(s2) and math.isfinite(s3)):
        return qx, qy, math.nan
    if qx == 0.0:
        return qx, qy, math.inf
    a, b, c = _covariance(z2, z3, d, s2, s3, qx, qy)
    lam = 0.5 * (a + c) + math.hypot(0.5 * (a - c), b)
    return qx, qy, math.sqrt(max(lam, 0.0))


def trilateration_covariance(
    z2: float, z3: float, d: float, s2: float, s3: float,
    dz2: float = 0.0, dz3: float = 0.0, s_dz: float = 0.0,
) -> tuple[float, float, float] | None:
    """``(sxx, sxy, syy)`` [m^2] of :func:`trilaterate`'s position: ``J diag(s2^2, s3^2)
    J'`` in the formation frame (the arguments as there); None where its sigma is not
    finite (a range, offset or sigma not finite, ``d <= 0``, or on the baseline, where
    ``J`` is singular)."""
    fix = trilaterate(z2, z3, d, s2, s3, dz2, dz3, s_dz)
    if fix is None or not math.isfinite(fix[2]):
        return None
    s2, s3 = horizontal_sigma(z2, dz2, s2, s_dz), horizontal_sigma(z3, dz3, s3, s_dz)
    return _covariance(horizontal(z2, dz2), horizontal(z3, dz3), d, s2, s3, fix[0], fix[1])


def _covariance(z2: float, z3: float, d: float, s2: float, s3: float, qx: float,
                qy: float) -> tuple[float, float, float]:
    """``J diag(s2^2, s3^2) J'`` (xx, xy, yy) [m^2] at the solution (qx != 0), horizontal
    ranges."""
    u = qy + 0.5 * d
    # J = [[dqx/dz2, dqx/dz3], [dqy/dz2, dqy/dz3]]
    jy2, jy3 = z2 / d, -z3 / d
    jx2, jx3 = (z2 - u * jy2) / qx, (-u * jy3) / qx
    a = jx2 * jx2 * s2 * s2 + jx3 * jx3 * s3 * s3
    b = jx2 * jy2 * s2 * s2 + jx3 * jy3 * s3 * s3
    c = jy2 * jy2 * s2 * s2 + jy3 * jy3 * s3 * s3
    return a, b, c
