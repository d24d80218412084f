"""Sound-speed profile of the simulated water column: travel times of straight rays.

``[channel] sound_speed_profile = [[depth, c], ...]`` (depth [m, positive down, strictly
increasing], c [m/s]) gives c(z) piecewise linear between the points and constant beyond the
first and the last. A frame travels the straight segment between the two transducers at
the harmonic mean of c over the depths the segment spans::

    T = L / c_h,   1 / c_h = (1 / (z_b - z_a)) * integral_{z_a}^{z_b} dz / c(z)

(exact for a straight ray: ds = (L / |z_b - z_a|) dz), with c_h = c(z_a) for a horizontal
ray. On a linear piece c = c_0 + g (z - z_0) the integral is ln(c_1 / c_0) / g.

What is modelled: only the travel time of the direct path. Not modelled: refraction (the
ray does not bend, Snell's law is ignored), hence no shadow zones, no turning points, no
change of the path length or of the arrival angle; surface and bottom reflections only as
the channel's statistical multipath outliers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence


def check_profile(points: Sequence[Sequence[float]]) -> list[tuple[float, float]]:
    """The profile as (depth, c) pairs; ValueError naming the reason when it is not one."""
    out: list[tuple[float, float]] = []
    for k, p in enumerate(points):
        if len(p) != 2:
            raise ValueError(f"point {k} must be [depth, c], got {list(p)}")
        z, c = float(p[0]), float(p[1])
        if not (math.isfinite(z) and math.isfinite(c)) or c <= 0.0:
            raise ValueError(f"point {k}: depth and c must be finite and c > 0, got {list(p)}")
        if out and z <= out[-1][0]:
            raise ValueError(f"point {k}: depths must increase strictly ({z} after "
                             f"{out[-1][0]})")
        out.append((z, c))
    if not out:
        raise ValueError("a sound-speed profile needs at least one [depth, c] point")
    return out


class SoundSpeedProfile:
    """c(z) piecewise linear (see the module docstring); depths [m], speeds [m/s]."""

    def __init__(self, points: Sequence[Sequence[float]]) -> None:
        self.points = check_profile(points)

    def speed(self, z: float) -> float:
        """c [m/s] at depth ``z`` [m] (the end values beyond the profile)."""
        pts = self.points
        if z <= pts[0][0]:
            return pts[0][1]
        for (z0, c0), (z1, c1) in zip(pts, pts[1:], strict=False):
            if z <= z1:
                return c0 + (c1 - c0) * (z - z0) / (z1 - z0)
        return pts[-1][1]

    def _slowness_integral(self, za: float, zb: float) -> float:
        """integral_{za}^{zb} dz / c(z) for za < zb [s]."""
        knots = [za] + [z for z, _ in self.points if za < z < zb] + [zb]
        total = 0.0
        for z0, z1 in zip(knots, knots[1:], strict=False):
            c0, c1 = self.speed(z0), self.speed(z1)
            if c0 == c1:
                total += (z1 - z0) / c0
            else:  # linear on the piece: (z1 - z0) ln(c1 / c0) / (c1 - c0)
                total += (z1 - z0) * math.log(c1 / c0) / (c1 - c0)
        return total

    def harmonic_mean(self, za: float, zb: float) -> float:
        """Harmonic mean of c [m/s] over the depths between ``za`` and ``zb`` [m]."""
        if za == zb:
            return self.speed(za)
        lo, hi = (za, zb) if za < zb else (zb, za)
        return (hi - lo) / self._slowness_integral(lo, hi)

    def travel_time(self, length: float, za: float, zb: float) -> float:
        """Time [s] of a straight ray of ``length`` [m] between depths ``za`` and ``zb``."""
        return length / self.harmonic_mean(za, zb)
