"""Vehicle interfaces: navigation sensors in, thruster commands out (see :mod:`.base`).

``VehicleConfig`` (:mod:`.config`) is the config section selecting the implementation by
``kind``: ``"hil"`` (SITL lockstep, :mod:`.hil`) or ``"hardware"`` (serial MAVLink,
:mod:`.hardware`); :func:`make_vehicle` builds the interface it describes. The configs are
imported at once; the interfaces (and the MAVLink dialect under them) only when first used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from medusa_onboard.common.clock import Clock, LockstepClock
from medusa_onboard.common.geo import GeoOrigin
from medusa_onboard.links.vehicle.config import HardwareConfig, HilConfig, VehicleConfig

if TYPE_CHECKING:
    from medusa_onboard.links.vehicle.base import VehicleInterface

__all__ = [
    "GnssFix",
    "HardwareConfig",
    "HardwareVehicle",
    "HilConfig",
    "HilVehicle",
    "VehicleConfig",
    "VehicleInterface",
    "make_vehicle",
]

_LAZY = {
    "GnssFix": "base",
    "VehicleInterface": "base",
    "HardwareVehicle": "hardware",
    "HilVehicle": "hil",
}


def __getattr__(name: str) -> Any:
    """The interfaces, imported on first use (PEP 562)."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def make_vehicle(
    cfg: HilConfig | HardwareConfig, sysid: int, clock: Clock, origin: GeoOrigin | None = None,
    *, role: str,
) -> VehicleInterface:
    """The vehicle interface ``cfg`` describes for vehicle ``sysid`` of ``role``
    (``"follower"`` / ``"leader"``: its HEARTBEAT type and whether GNSS navigates); HIL
    needs the daemon's LockstepClock."""
    if isinstance(cfg, HilConfig):
        from medusa_onboard.links.vehicle.hil import HilVehicle

        if not isinstance(clock, LockstepClock):
            raise TypeError("the HIL vehicle link needs a LockstepClock")
        return HilVehicle.from_config(cfg, clock, sysid, origin, role=role)
    from medusa_onboard.links.vehicle.hardware import HardwareVehicle

    return HardwareVehicle(cfg, sysid, origin, clock, role=role)
