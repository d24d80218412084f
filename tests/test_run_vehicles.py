"""``medusa-sitl run``'s vehicles come from the mission's plan: one daemon per id, its config
the shipped one when it fits, else generated from the role's template (and loadable by the
daemon for that plan); the port checks cover the plan's ids."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from conftest import MISSIONS, VEHICLES
from test_fleet_ids import fleet_mission

from medusa_onboard.daemon.role_core import load_run
from medusa_onboard.roles.follower import Follower
from medusa_onboard.roles.leader import Leader
from sitl.mission import load_mission
from sitl.multiprocess.run import check_gcs_port, check_port_base, run_ports, write_run_keys
from sitl.multiprocess.vehicles import run_vehicles, write_configs

PAPER = MISSIONS / "paper_lawnmower.toml"


def test_the_papers_three_vehicles_run_their_shipped_configs() -> None:
    vs = run_vehicles(load_mission(PAPER), VEHICLES)
    assert [(v.name, v.sysid, v.role, v.generated) for v in vs] == [
        ("follower", 1, "follower", False), ("leader2", 2, "leader", False),
        ("leader3", 3, "leader", False)]
    assert [v.config(Path("/nowhere")) for v in vs] == [
        VEHICLES / "follower.toml", VEHICLES / "leader2.toml", VEHICLES / "leader3.toml"]


def test_a_fleet_gets_a_config_per_follower_that_its_daemon_loads(tmp_path: Path) -> None:
    mission = fleet_mission(tmp_path)
    vs = run_vehicles(load_mission(mission), VEHICLES)
    assert [(v.name, v.sysid, v.generated) for v in vs] == [
        ("follower1", 1, True), ("follower4", 4, True), ("leader2", 2, False),
        ("leader3", 3, False)]
    out = tmp_path / "run"
    write_configs(vs, out)
    assert sorted(p.name for p in (out / "vehicles").iterdir()) == ["follower1.toml",
                                                                     "follower4.toml"]
    for v in vs:
        run = load_run(v.config(out), "sim", port_base=30000, mission=mission)
        assert run.settings.sysid == v.sysid and run.settings.name == v.name
        assert isinstance(run.core, Follower if v.role == "follower" else Leader)
    data = tomllib.loads((out / "vehicles" / "follower4.toml").read_text())
    assert Path(data["mission"]).is_absolute() and Path(data["mission"]).is_file()


def test_leaders_of_other_ids_are_generated_from_the_leader_template(tmp_path: Path) -> None:
    mission = tmp_path / "m.toml"
    mission.write_text(f'extends = "{PAPER}"\n[ranging]\nleaders = [6, 5]\n')
    vs = run_vehicles(load_mission(mission), VEHICLES)
    assert [(v.name, v.sysid, v.generated) for v in vs] == [
        ("follower", 1, False), ("leader6", 6, True), ("leader5", 5, True)]
    assert vs[1].template == VEHICLES / "leader2.toml"  # the first leader*.toml by name
    write_configs(vs, tmp_path / "run")
    port = load_run(vs[1].config(tmp_path / "run"), "sim", mission=mission).core
    assert isinstance(port, Leader) and port.sysid == 6 and port.side == -1  # port: first
    keys = write_run_keys(tmp_path / "keys", (1, 6, 5))
    assert sorted(p.name for p in keys.iterdir()) == [
        "fleet.key", "vehicle-1.key", "vehicle-5.key", "vehicle-6.key"]


def test_a_missing_template_is_named(tmp_path: Path) -> None:
    (tmp_path / "leader2.toml").write_text((VEHICLES / "leader2.toml").read_text())
    with pytest.raises(ValueError, match="follower.toml: vehicle config not found"):
        run_vehicles(load_mission(PAPER), tmp_path)


def test_the_port_checks_cover_the_plans_ids() -> None:
    check_port_base(65000, (1, 2, 3))  # today's block fits below 65536
    with pytest.raises(ValueError, match="outside 1..65535"):
        check_port_base(65000, (1, 60, 2, 3))
    ports = run_ports(20000, (1, 4, 2, 3))
    assert max(ports) == 20000 + 10 * 4 + 4 and 20041 in ports  # follower 4's block
    with pytest.raises(ValueError, match="one of the run's own ports"):
        check_gcs_port(20041, 20000, (1, 4, 2, 3))
    check_gcs_port(20041, 20000, (1, 2, 3))
