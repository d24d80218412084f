"""Acoustic modem drivers: one abstraction (``base``), three drivers, and the factory.

``simulated`` (SITL, UDP to the world), ``serial`` (transparent modem on a serial port),
``can`` (modem behind CAN with ISO-TP). :func:`make_driver` picks one from a
:data:`ModemConfig`; a driver module (and its transport library: pyserial, python-can) is
imported only when its kind is used.
"""

from __future__ import annotations

from medusa_onboard.common.clock import Clock
from medusa_onboard.links.modem.base import (
    BuildFn,
    CanModemConfig,
    LinkReport,
    ModemConfig,
    ModemConfigBase,
    ModemDriver,
    ReceivedPacket,
    SerialModemConfig,
    SimulatedModemConfig,
    parse_modem_config,
)

__all__ = [
    "BuildFn",
    "CanModemConfig",
    "LinkReport",
    "ModemConfig",
    "ModemConfigBase",
    "ModemDriver",
    "ReceivedPacket",
    "SerialModemConfig",
    "SimulatedModemConfig",
    "make_driver",
    "parse_modem_config",
]


def make_driver(
    cfg: SimulatedModemConfig | SerialModemConfig | CanModemConfig, clock: Clock, sysid: int
) -> ModemDriver:
    """The driver for ``cfg.kind``. ``sysid`` is the vehicle's MAVLink system id (the
    simulated modem announces itself with it; the hardware drivers do not need it)."""
    if isinstance(cfg, SimulatedModemConfig):
        from medusa_onboard.links.modem.simulated import SimulatedModem

        return SimulatedModem(cfg, clock, sysid)
    if isinstance(cfg, SerialModemConfig):
        from medusa_onboard.links.modem.serial import SerialModem

        return SerialModem(cfg, clock)
    if isinstance(cfg, CanModemConfig):
        from medusa_onboard.links.modem.can import CanModem

        return CanModem(cfg, clock)
    raise TypeError(f"not a modem config: {type(cfg).__name__}")
