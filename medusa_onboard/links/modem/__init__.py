"""Acoustic modem drivers: one abstraction (``base``), their configs (``configs``), and the
registry that makes a driver from a config (``registry``: python-can style, a kind names a
module and a class, imported when opened).

Kinds: ``simulated`` (SITL, UDP to the world), ``serial`` (transparent modem on a serial
port), ``can`` (modem behind CAN with ISO-TP). A driver module (and its transport library:
pyserial, python-can) is imported only when its kind is used.
"""

from __future__ import annotations

from medusa_onboard.links.modem.base import (
    BuildFn,
    LinkReport,
    ModemDriver,
    ReceivedPacket,
)
from medusa_onboard.links.modem.configs import (
    CanModemConfig,
    EvologicsModemConfig,
    ModemConfig,
    ModemConfigBase,
    SerialModemConfig,
    SimulatedModemConfig,
    parse_modem_config,
)
from medusa_onboard.links.modem.registry import BACKENDS, make_driver

__all__ = [
    "BACKENDS",
    "BuildFn",
    "CanModemConfig",
    "EvologicsModemConfig",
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
