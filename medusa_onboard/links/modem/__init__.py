"""Acoustic modem drivers: one abstraction (``base``), three drivers.

``simulated`` (SITL, UDP to the world), ``serial`` (transparent modem on a serial port),
``can`` (modem behind CAN with ISO-TP). :func:`make_driver` picks one from a
:data:`ModemConfig`; the driver modules import their transport libraries only when used.
"""

from medusa_onboard.links.modem.base import (
    Backoff,
    BuildFn,
    CanModemConfig,
    LinkReport,
    ModemConfig,
    ModemConfigBase,
    ModemDriver,
    ReceivedPacket,
    SerialModemConfig,
    SimulatedModemConfig,
    make_driver,
    parse_modem_config,
)

__all__ = [
    "Backoff",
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
