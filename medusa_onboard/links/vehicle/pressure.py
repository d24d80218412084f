"""Depth <-> absolute pressure of sea water: how a vehicle link carries a pressure-depth
reading (HIL_SENSOR.abs_pressure in SITL, SCALED_PRESSURE[2].press_abs on hardware).

Hydrostatics, no compressibility, no temperature or salinity profile::

    p [hPa] = p_surface + rho g z / 100,   z [m, positive down]

rho = :data:`RHO_SEA` (1025 kg/m^3), g = :data:`G` (9.80665 m/s^2): 100.5 hPa (1.005 dbar)
per metre, i.e. 1 dbar ~ 0.995 m. ``p_surface`` is :data:`SURFACE_HPA` (1013.25 hPa, the
standard atmosphere) unless a link is told otherwise (the hardware link's
``surface_pressure``: a vehicle zeroed at the surface on the day).
"""

from __future__ import annotations

RHO_SEA = 1025.0
"""Sea-water density [kg/m^3]."""
G = 9.80665
"""Standard gravity [m/s^2]."""
SURFACE_HPA = 1013.25
"""Standard atmospheric pressure at the surface [hPa]."""
_HPA_PER_M = RHO_SEA * G / 100.0


def depth_to_pressure(depth: float, surface: float = SURFACE_HPA) -> float:
    """Absolute pressure [hPa] at ``depth`` [m, positive down] under ``surface`` [hPa]."""
    return surface + _HPA_PER_M * depth


def pressure_to_depth(pressure: float, surface: float = SURFACE_HPA) -> float:
    """Depth [m, positive down] where the absolute pressure is ``pressure`` [hPa]."""
    return (pressure - surface) / _HPA_PER_M
