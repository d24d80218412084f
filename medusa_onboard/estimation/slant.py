"""Slant ranges under water: the horizontal side of the triangle, its noise, a slot's geometry.

An acoustic range ``r`` [m] is the *slant* distance between two transducers. With the
vertical offset ``dz = z_follower_transducer - z_leader_transducer`` [m, depth positive
down] known (the follower's pressure sensor minus the leader's transducer depth), the
horizontal distance is ``h = sqrt(r^2 - dz^2)`` and, the other way, ``r = sqrt(h^2 +
dz^2)``. The formation (eps, delta, the side d, the slots) is horizontal, so the
estimators work on ``h``.

Noise (first order): ``dh = (r dr - dz d(dz)) / h``, so ``sigma_h^2 = (r^2 sigma_r^2 +
dz^2 sigma_dz^2) / h^2``: the range noise is amplified by ``r / h``, without bound as the
follower comes under the leader (``h -> 0``). There ``h^2 = r^2 - dz^2`` is still known to
about ``2 m``, ``m = sqrt(r^2 sigma_r^2 + dz^2 sigma_dz^2)``, so ``h`` itself to about
``sqrt(2 m)``: :func:`horizontal_sigma` is capped at that. A range shorter than ``|dz|``
is impossible (noise, or a wrong depth): :func:`horizontal` clamps it to ``h = 0`` and
:func:`impossible` says so, for the caller to count.

``dz == 0`` returns the range itself (no arithmetic on it): a surface mission's numbers
stay bit for bit. :func:`measurement_variance` is a slant range's variance in the joint
estimator's EKF (:mod:`medusa_onboard.estimation.joint`). Pure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def impossible(r: float, dz: float) -> bool:
    """True when the slant range ``r`` [m] is shorter than the vertical offset ``|dz|`` [m]
    (no horizontal distance fits: :func:`horizontal` clamps it to 0)."""
    return r < abs(dz)


def horizontal(r: float, dz: float) -> float:
    """Horizontal distance ``sqrt(r^2 - dz^2)`` [m] from the slant range ``r`` [m] and the
    vertical offset ``dz`` [m]; 0 where ``r < |dz|`` (:func:`impossible`); ``r`` itself
    when ``dz == 0``."""
    if dz == 0.0:
        return r
    if impossible(r, dz):
        return 0.0
    return math.sqrt((r - dz) * (r + dz))  # r^2 - dz^2 without cancellation


def slant(h: float, dz: float) -> float:
    """Slant range ``sqrt(h^2 + dz^2)`` [m] from the horizontal distance ``h`` [m] and the
    vertical offset ``dz`` [m]; ``h`` itself when ``dz == 0``."""
    return h if dz == 0.0 else math.hypot(h, dz)


def horizontal_sigma(r: float, dz: float, sigma_r: float, sigma_dz: float) -> float:
    """1-sigma [m] of :func:`horizontal` from the range's ``sigma_r`` [m] and the offset's
    ``sigma_dz`` [m]: first order ``sqrt(r^2 sigma_r^2 + dz^2 sigma_dz^2) / h``, capped at
    ``sqrt(2 m)`` (``m`` that square root, see the module docstring) where ``h -> 0`` or
    the range is impossible, never below ``m / r`` (>= ``sigma_r``: a projection adds
    noise, at centimetre ranges too); ``sigma_r`` itself when ``dz == 0``."""
    if dz == 0.0:
        return sigma_r
    m = math.hypot(r * sigma_r, dz * sigma_dz)
    cap = max(math.sqrt(2.0 * m), m / r) if r > 0.0 else math.sqrt(2.0 * m)
    h = horizontal(r, dz)
    return max(sigma_r, cap if h * cap <= m else m / h)  # floor: m / r underflows at r ~ 0


def measurement_variance(
    sigma: float, r: float, H: np.ndarray, P: np.ndarray, dz: float, dz_var: float
) -> float:
    """Variance [m^2] of one slant range ``r`` [m] (Jacobian ``H``, prior ``P``) with the
    vertical offset ``dz`` [m] known to ``dz_var`` [m^2]: ``sigma^2`` (the range's own
    noise, ``sigma`` [m]) + ``(dz / r)^2 dz_var`` + the second-order term of the curvature
    ``k = dz^2 / r^3`` along the horizontal direction ``u`` of ``H``, ``(k u' P u)^2 / 2``
    (a Gaussian second-order filter's, for that direction only: 0 at the surface, where
    the filter is the plain EKF it was). ``sigma^2`` exactly when ``dz == 0`` (or ``r``
    is 0: a vanishing offset on the leader)."""
    if dz == 0.0 or r <= 0.0:
        return sigma**2
    hx, hy = float(H[0, 0]), float(H[0, 1])
    n2 = hx * hx + hy * hy  # (h / r)^2
    if n2 > 0.0:
        puu = (hx * hx * float(P[0, 0]) + 2.0 * hx * hy * float(P[0, 1])
               + hy * hy * float(P[1, 1])) / n2
    else:  # straight under the leader: no direction, the trace bounds them all
        puu = float(P[0, 0] + P[1, 1])
    k = dz * dz / r**3
    return sigma**2 + (dz / r) ** 2 * dz_var + 0.5 * (k * puu) ** 2


@dataclass(frozen=True)
class SlotGeometry:
    """A formation slot seen through slant ranges: ``slant`` range [m] at the slot,
    ``ratio`` = r / h (the noise amplification), ``usable`` and the ``reason``."""

    usable: bool
    slant: float
    ratio: float
    reason: str


def check_slot(d: float, dz: float, max_ratio: float) -> SlotGeometry:
    """Whether a slot at horizontal side ``d`` [m] from a leader, ``dz`` [m] below (or
    above) its transducer, is usable: the range noise amplification ``r / h`` at the slot
    at most ``max_ratio`` (>= 1). ValueError for ``max_ratio < 1`` (never met, even at the
    surface) or not finite values."""
    if not (math.isfinite(d) and math.isfinite(dz) and math.isfinite(max_ratio)):
        raise ValueError(f"slot geometry: d = {d}, dz = {dz}, max_ratio = {max_ratio} must be "
                         "finite")
    if max_ratio < 1.0:
        raise ValueError(f"slot geometry: max_ratio = {max_ratio} is below 1 (r / h >= 1 "
                         "always)")
    if d <= 0.0:
        return SlotGeometry(False, abs(dz), math.inf,
                            f"horizontal side d = {d:g} m: the slot must be beside the leader")
    r = slant(d, dz)
    ratio = r / d
    if ratio > max_ratio:
        d_min = abs(dz) / math.sqrt(max_ratio**2 - 1.0) if max_ratio > 1.0 else math.inf
        return SlotGeometry(
            False, r, ratio,
            f"slot at d = {d:g} m with dz = {dz:g} m: slant range {r:.1f} m amplifies the "
            f"range noise {ratio:.2f} times on the horizontal side, above max_ratio = "
            f"{max_ratio:g} (needs d >= {d_min:.1f} m at this depth offset)",
        )
    return SlotGeometry(True, r, ratio,
                        f"slot at d = {d:g} m with dz = {dz:g} m: noise amplification "
                        f"{ratio:.2f} <= {max_ratio:g}")
