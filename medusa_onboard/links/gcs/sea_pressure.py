"""Depth <-> absolute pressure of sea water, for the ground station's SCALED_PRESSURE.

p = P_SURFACE + RHO_SEA * G * depth, with depth [m, positive down] and p [hPa], RHO_SEA
the HIL link's sea-water density (1025 kg/m^3): 1 dbar
(100 hPa) is 0.9948 m at these constants. Private to the GCS telemetry and the monitor for
now; the vehicle link's pressure sensor conversion is to share these numbers.
"""

from __future__ import annotations

from medusa_onboard.links.vehicle.hil import RHO_WATER as RHO_SEA  # sea water [kg/m^3]

G = 9.80665
"""Standard gravity [m/s^2]."""
P_SURFACE = 1013.25
"""Absolute pressure at the surface [hPa] (one standard atmosphere)."""

_HPA_PER_M = RHO_SEA * G / 100.0  # hPa per metre of sea water


def pressure_of_depth(depth: float) -> float:
    """Absolute pressure [hPa] at ``depth`` [m, positive down]."""
    return P_SURFACE + _HPA_PER_M * depth


def depth_of_pressure(press_abs: float) -> float:
    """Depth [m, positive down] of an absolute pressure [hPa] (the inverse)."""
    return (press_abs - P_SURFACE) / _HPA_PER_M
