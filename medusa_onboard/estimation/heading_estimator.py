"""Range-only formation-heading estimator (paper II-D).

With interior angles ``theta_i`` of the triangle (law of cosines on z2, z3, d), the range
rates ``z_i'`` from the range filters, the follower's speed ``v`` and heading ``psi`` and the
formation-speed estimate ``xi`` (the speed law's integral state):

    psi_f^2 = asin((xi/v) sin(theta2) - z2'/v) - theta2 + psi
    psi_f^3 = asin(-(xi/v) sin(theta3) + z3'/v) + theta3 + psi

combined by circular mean. With 4 s ranges the rates are poor, so the piggybacked heading is
the default; this estimator is selectable (``heading_source = "ranges"``).
"""

from __future__ import annotations

import math

from medusa_onboard.common.angles import circular_mean, wrap_pi


def interior_angles(z2: float, z3: float, d: float) -> tuple[float, float]:
    """Angles theta2, theta3 [rad] at leaders 2 and 3 of the triangle (follower, 2, 3)."""
    c2 = (z2 * z2 + d * d - z3 * z3) / (2.0 * d * z2)
    c3 = (z3 * z3 + d * d - z2 * z2) / (2.0 * d * z3)
    return math.acos(max(-1.0, min(1.0, c2))), math.acos(max(-1.0, min(1.0, c3)))


def _asin(x: float) -> float:
    return math.asin(max(-1.0, min(1.0, x)))


def range_only_heading(
    z2: float, z3: float, z2_dot: float, z3_dot: float, d: float, v: float, psi: float, xi: float,
    v_min: float = 0.05,
) -> float | None:
    """Formation heading [rad] from ranges [m], range rates [m/s], own speed [m/s] and heading.

    Returns None while the follower is too slow (``v < v_min``) for the formulas to hold.
    """
    if v < v_min or z2 <= 0 or z3 <= 0:
        return None
    th2, th3 = interior_angles(z2, z3, d)
    p2 = _asin((xi / v) * math.sin(th2) - z2_dot / v) - th2 + psi
    p3 = _asin(-(xi / v) * math.sin(th3) + z3_dot / v) + th3 + psi
    return wrap_pi(circular_mean((p2, p3)))
