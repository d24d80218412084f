"""Vehicle interfaces: navigation sensors in, thruster commands out (see :mod:`.base`).

``VehicleConfig`` is the config section selecting the implementation by ``kind``:
``"hil"`` (SITL lockstep, :mod:`.hil`) or ``"hardware"`` (serial MAVLink, :mod:`.hardware`);
:func:`make_vehicle` builds the interface it describes.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from medusa_onboard.common.clock import Clock, LockstepClock
from medusa_onboard.common.geo import GeoOrigin
from medusa_onboard.links.vehicle.base import FOLLOWER_SYSID, GnssFix, VehicleInterface
from medusa_onboard.links.vehicle.hardware import HardwareConfig, HardwareVehicle
from medusa_onboard.links.vehicle.hil import HilConfig, HilVehicle

VehicleConfig = Annotated[HilConfig | HardwareConfig, Field(discriminator="kind")]

__all__ = [
    "FOLLOWER_SYSID",
    "GnssFix",
    "HardwareConfig",
    "HardwareVehicle",
    "HilConfig",
    "HilVehicle",
    "VehicleConfig",
    "VehicleInterface",
    "make_vehicle",
]


def make_vehicle(
    cfg: HilConfig | HardwareConfig, sysid: int, clock: Clock, origin: GeoOrigin | None = None
) -> VehicleInterface:
    """The vehicle interface ``cfg`` describes; HIL needs the daemon's LockstepClock."""
    if isinstance(cfg, HilConfig):
        if not isinstance(clock, LockstepClock):
            raise TypeError("the HIL vehicle link needs a LockstepClock")
        return HilVehicle.from_config(cfg, clock, sysid, origin)
    return HardwareVehicle(cfg, sysid, origin, clock)
