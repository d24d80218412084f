"""The modem factory as a registry, the way python-can keeps its interfaces (``BACKENDS``).

:data:`BACKENDS` maps a config's ``kind`` to the module and class of its driver; the module
(and its transport library: pyserial, python-can, ...) is imported only when a driver of
that kind is made. The base and the configs know no driver: a new modem is one new module,
its config model in :mod:`medusa_onboard.links.modem.configs` and one line here.
"""

from __future__ import annotations

import importlib
from typing import Any

from medusa_onboard.common.clock import Clock
from medusa_onboard.links.modem.base import ModemDriver
from medusa_onboard.links.modem.configs import ModemConfigBase

BACKENDS: dict[str, tuple[str, str]] = {
    "simulated": ("medusa_onboard.links.modem.simulated", "SimulatedModem"),
    "serial": ("medusa_onboard.links.modem.serial", "SerialModem"),
    "can": ("medusa_onboard.links.modem.can", "CanModem"),
    "evologics": ("medusa_onboard.links.modem.evologics.driver", "EvologicsModem"),
}
"""kind -> (module, class) of its driver."""

NEEDS_SYSID = frozenset({"simulated"})
"""Kinds whose driver takes the vehicle's MAVLink system id (the simulated modem announces
itself to the world with it; a real modem has an acoustic address of its own)."""


def driver_class(kind: str) -> type[ModemDriver]:
    """The driver class registered for ``kind`` (imports its module). KeyError names the
    kinds there are."""
    try:
        module, name = BACKENDS[kind]
    except KeyError:
        raise KeyError(f"no modem driver {kind!r}: one of {sorted(BACKENDS)}") from None
    cls: Any = getattr(importlib.import_module(module), name)
    return cls


def make_driver(cfg: ModemConfigBase, clock: Clock, sysid: int) -> ModemDriver:
    """The driver for ``cfg.kind`` on ``clock``. ``sysid`` is the vehicle's MAVLink system
    id (passed to the kinds of :data:`NEEDS_SYSID` only)."""
    kind = getattr(cfg, "kind", None)
    if not isinstance(kind, str):
        raise TypeError(f"not a modem config: {type(cfg).__name__}")
    cls = driver_class(kind)
    if kind in NEEDS_SYSID:
        return cls(cfg, clock, sysid)  # type: ignore[call-arg]
    return cls(cfg, clock)
