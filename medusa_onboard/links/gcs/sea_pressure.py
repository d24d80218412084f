"""Depth <-> absolute pressure of sea water, for the ground station's SCALED_PRESSURE.

The numbers and the conversion are the vehicle links' (:mod:`medusa_onboard.links.vehicle.
pressure`: p = P_SURFACE + RHO_SEA * G * depth, depth [m, positive down], p [hPa], 1025
kg/m^3 sea water: 1 dbar (100 hPa) is 0.9948 m), under the names the telemetry and the
monitor use, at the standard surface pressure.
"""

from __future__ import annotations

from medusa_onboard.links.vehicle.pressure import (  # noqa: F401 (the constants, re-exported)
    RHO_SEA,
    G,
    depth_to_pressure,
    pressure_to_depth,
)
from medusa_onboard.links.vehicle.pressure import SURFACE_HPA as P_SURFACE


def pressure_of_depth(depth: float) -> float:
    """Absolute pressure [hPa] at ``depth`` [m, positive down]."""
    return depth_to_pressure(depth, P_SURFACE)


def depth_of_pressure(press_abs: float) -> float:
    """Depth [m, positive down] of an absolute pressure [hPa] (the inverse)."""
    return pressure_to_depth(press_abs, P_SURFACE)
