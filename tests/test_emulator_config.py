"""What a mission and a vehicle config say about the emulated modems: the evologics sim
profile derived from the run's ports, and bad values named by file, key and reason."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
from conftest import MISSIONS, VEHICLES
from test_daemon import to_toml

from medusa_onboard.common.config import ConfigError
from medusa_onboard.daemon.vehicle_config import load_vehicle_config
from medusa_onboard.links.modem.configs import EvologicsModemConfig, SimulatedModemConfig
from medusa_onboard.links.sim_ports import sim_ports
from sitl.mission import load_mission

EVO = MISSIONS / "paper_lawnmower_evologics.toml"


def test_the_sim_profile_drives_the_run_s_emulator_when_the_mission_says_so() -> None:
    s = load_vehicle_config(VEHICLES / "leader3.toml", "sim", port_base=15000, mission=EVO)
    m = s.modem
    assert isinstance(m, EvologicsModemConfig)
    assert (m.transport, m.host, m.port) == ("tcp", "127.0.0.1", sim_ports(15000, 3).modem_tcp)
    assert (m.local_address, m.sound_speed, m.ims_lead) == (3, 1500, 0.2)
    plain = load_vehicle_config(VEHICLES / "leader3.toml", "sim", port_base=15000)
    assert isinstance(plain.modem, SimulatedModemConfig)  # the paper mission: as before


def _vehicle(tmp: Path, **evologics) -> Path:
    data = tomllib.loads((VEHICLES / "follower.toml").read_text())
    data["mission"] = str(EVO)
    data["profile"]["sim"]["evologics"] = evologics
    p = tmp / "follower.toml"
    p.write_text(to_toml(data))
    return p


def test_sim_profile_driver_keys_pass_and_derived_ones_are_refused(tmp_path) -> None:
    s = load_vehicle_config(_vehicle(tmp_path, timing="host", ims_lead=0.5), "sim")
    assert s.modem.timing == "host" and s.modem.ims_lead == 0.5
    with pytest.raises(ConfigError, match=r"follower.toml.*profile\.sim\.evologics\.port.*"
                                          r"derived"):
        load_vehicle_config(_vehicle(tmp_path, port=9200), "sim")
    with pytest.raises(ConfigError, match=r"profile\.sim\.evologics\.timing"):
        load_vehicle_config(_vehicle(tmp_path, timing="sometimes"), "sim")


@pytest.mark.parametrize(("table", "key", "why"), [
    ({"modem": "acme"}, "sitl.modem", "simulated"),
    ({"evologics": {"clock_offset": {"1": -2.0}}}, "sitl.evologics.clock_offset", "below 0"),
    ({"evologics": {"clock_drift_ppm": {"0": 5.0}}}, "sitl.evologics.clock_drift_ppm",
     "sysids"),
    ({"evologics": {"reboot_at": {"2": [10.0, "nan"]}}}, "sitl.evologics.reboot_at", ""),
    ({"evologics": {"boot_time": -1.0}}, "sitl.evologics.boot_time", "greater"),
])
def test_bad_emulator_keys_are_named(tmp_path, table, key, why) -> None:
    p = tmp_path / "m.toml"
    p.write_text(f'extends = "{EVO}"\n' + to_toml({"sitl": table}))
    with pytest.raises(ConfigError, match=r"m\.toml.*" + re.escape(key) + ".*" + why):
        load_mission(p)
