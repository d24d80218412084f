"""The modem registry: every config kind has a driver, drivers are imported when made."""

from __future__ import annotations

import subprocess
import sys
import typing

import pytest

from medusa_onboard.common.clock import LockstepClock
from medusa_onboard.links.modem import configs
from medusa_onboard.links.modem.registry import BACKENDS, driver_class, make_driver


def _config_kinds() -> set[str]:
    union = typing.get_args(typing.get_args(configs.ModemConfig)[0])
    return {typing.get_args(c.model_fields["kind"].annotation)[0] for c in union}


def test_every_config_kind_has_a_registered_driver_and_back() -> None:
    assert _config_kinds() == set(BACKENDS)
    for kind in BACKENDS:
        cls = driver_class(kind)
        assert cls.__name__ == BACKENDS[kind][1]


def test_unknown_kind_names_the_known_ones() -> None:
    with pytest.raises(KeyError, match="'simulated'"):
        driver_class("telepathy")


def test_make_driver_builds_the_kind_asked() -> None:
    sim = configs.parse_modem_config({"kind": "simulated", "world_port": 40000})
    drv = make_driver(sim, LockstepClock(), sysid=1)
    assert type(drv).__name__ == "SimulatedModem" and drv.sysid == 1
    ser = configs.parse_modem_config({"kind": "serial", "port": "/dev/null"})
    assert type(make_driver(ser, LockstepClock(), sysid=1)).__name__ == "SerialModem"


def test_configs_and_registry_import_no_driver_or_transport() -> None:
    code = ("import sys, medusa_onboard.links.modem as m; "
            "m.parse_modem_config({'kind': 'can'}); "
            "bad = [n for n in ('can', 'serial_asyncio_fast', 'medusa_onboard.links.modem.can',"
            " 'medusa_onboard.links.modem.serial') if n in sys.modules]; print(bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=60)
    assert out.stdout.strip() == "[]"
