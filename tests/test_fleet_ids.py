"""No system id is a role's constant: the daemon's role and sysid against the mission's
plan, and the SITL port block sized by the plan's ids."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from test_daemon import MISSION, write_config

from medusa_onboard.common.config import ConfigError
from medusa_onboard.daemon.role_core import load_run
from medusa_onboard.daemon.vehicle_config import RUN_PORTS
from medusa_onboard.links.sim_ports import run_block, sim_ports
from medusa_onboard.roles.follower import Follower
from medusa_onboard.roles.leader import Leader

FLEET = """
[[fleet.followers]]
id = 1
[[fleet.followers]]
id = 4
slot = { name = "far", offset = [20.0, 0.0] }
"""


def fleet_mission(tmp_path: Path) -> Path:
    """The paper mission with a second follower, id 4, 20 m behind the leaders' midpoint."""
    p = tmp_path / "fleet.toml"
    p.write_text(f'extends = "{MISSION}"\n{FLEET}')
    return p


def test_a_follower_of_the_fleet_gets_its_own_core(tmp_path: Path) -> None:
    mission = fleet_mission(tmp_path)
    run = load_run(write_config(tmp_path, "follower", sysid=4), "sim", mission=mission)
    assert isinstance(run.core, Follower) and run.core.cfg.sysid == 4
    assert run.core.cfg.slot == pytest.approx((run.plan.slots[4].r2, run.plan.slots[4].r3))
    lead = load_run(write_config(tmp_path, "leader3"), "sim", mission=mission)
    assert isinstance(lead.core, Leader) and lead.core.cfg.followers == (1, 4)


def test_an_id_the_plan_lacks_is_named_with_the_file_and_key(tmp_path: Path) -> None:
    cfg = write_config(tmp_path, "follower", sysid=7)
    with pytest.raises(ConfigError) as e:
        load_run(cfg, "sim", mission=fleet_mission(tmp_path))
    text = str(e.value)
    assert str(cfg) in text and "sysid" in text and "[1, 4]" in text and "[2, 3]" in text


def test_a_role_the_plan_does_not_give_that_id_is_named(tmp_path: Path) -> None:
    cfg = write_config(tmp_path, "leader2", sysid=4)  # 4 is a follower of the fleet
    with pytest.raises(ConfigError) as e:
        load_run(cfg, "sim", mission=fleet_mission(tmp_path))
    text = str(e.value)
    assert str(cfg) in text and ": role:" in text and "follower" in text


def test_the_run_block_covers_the_plans_ids_and_is_todays_for_three() -> None:
    assert run_block((1, 2, 3)) == RUN_PORTS == 40  # every mission without a fleet
    assert run_block((1, 4, 5, 2, 3)) == 60
    base = 20000
    for i in (1, 4, 5, 2, 3):
        own = sim_ports(base, i)
        assert base <= min(own.all()) and max(own.all()) < base + run_block((1, 4, 5, 2, 3))


@given(st.integers(1024, 60_000), st.integers(0, 200))
def test_fleet_runs_whose_bases_differ_by_the_block_never_share_a_port(b1: int, extra: int
                                                                       ) -> None:
    ids = (1, 4, 5, 6, 2, 3)
    b2 = b1 + run_block(ids) + extra
    assume(b2 + run_block(ids) <= 65_535)

    def ports(b: int) -> set[int]:
        return {p for i in ids for p in sim_ports(b, i).all()}

    assert not ports(b1) & ports(b2)


def test_keygen_makes_a_key_for_every_vehicle_of_a_mission(tmp_path: Path, capsys) -> None:
    from medusa_onboard.monitor import cli

    out = tmp_path / "keys"
    assert cli.main(["keygen", "--out", str(out), "--mission", str(fleet_mission(tmp_path))]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "fleet.key", "vehicle-1.key", "vehicle-2.key", "vehicle-3.key", "vehicle-4.key"]
    bad = tmp_path / "bad.toml"
    bad.write_text(f'extends = "{MISSION}"\n[ranging]\nleaders = [2, 2]\n')
    assert cli.main(["keygen", "--out", str(tmp_path / "k2"), "--mission", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "--mission" in err and "ranging.leaders" in err and not (tmp_path / "k2").exists()


def test_fault_targets_are_checked_against_the_plans_roles(tmp_path: Path) -> None:
    from sitl.mission import load_mission

    mission = fleet_mission(tmp_path)
    load_mission(mission, overrides={"faults": [
        {"kind": "kill", "target": 4, "start": 10.0, "end": 20.0},
        {"kind": "depth_lost", "target": 4, "start": 10.0}]})  # a follower of the fleet
    for fault, key, reason in (
            ({"kind": "kill", "target": 7, "start": 1.0}, "faults.0.target", "none of"),
            ({"kind": "depth_lost", "target": 2, "start": 1.0}, "faults.0.target",
             "targets the followers"),
            ({"kind": "heading_corrupt", "target": 4, "start": 1.0}, "faults.0.target",
             "targets a leader")):
        with pytest.raises(ConfigError) as e:
            load_mission(mission, overrides={"faults": [fault]})
        assert key in str(e.value) and reason in str(e.value) and str(mission) in str(e.value)
