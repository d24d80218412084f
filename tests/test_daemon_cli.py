"""The daemon's command line: flag checks, configuration errors, the vehicle config's ports
and the start-up cost.

In process (``cli.main``) where nothing gets opened; as a real ``python -X importtime -m
medusa_onboard.daemon`` process where what a start imports is the point. Nothing here binds
a port: the default GCS port 14550 is only asserted on resolved configs.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from test_daemon import MISSION, REPO, VEHICLES, write_config

from medusa_onboard.common.config import ConfigError
from medusa_onboard.daemon import cli
from medusa_onboard.daemon.role_core import ESTIMATE_COLUMNS, RANGE_COLUMNS
from medusa_onboard.daemon.vehicle_config import (
    RUN_PORTS,
    gcs_port_range,
    load_vehicle_config,
    port_base_range,
)
from medusa_onboard.links.sim_ports import sim_ports
from medusa_onboard.links.vehicle.hil import hil_ports

PORT_LO, PORT_HI = port_base_range()

# packages a daemon must not import to answer --help or a bad flag
HEAVY = {"numpy", "pydantic", "filterpy", "scipy", "matplotlib", "serial",
         "serial_asyncio_fast", "can", "isotp", "pymavlink", "tqdm", "asyncio", "sitl"}
# what only a run needs: not imported when the configuration is refused
RUN_ONLY = {"medusa_onboard.daemon.app", "medusa_onboard.daemon.link_set",
            "medusa_onboard.daemon.loop", "medusa_onboard.daemon.frame",
            "medusa_onboard.daemon.gcs_feed", "medusa_onboard.links.radio",
            "medusa_onboard.links.gcs.link", "medusa_onboard.links.modem.simulated",
            "medusa_onboard.links.modem.serial", "medusa_onboard.links.modem.can",
            "matplotlib", "can", "isotp", "tqdm", "sitl"}


def daemon_imports(*args: str) -> tuple[subprocess.CompletedProcess[str], set[str]]:
    """Run ``python -X importtime -m medusa_onboard.daemon ARGS``; (result, modules imported)."""
    p = subprocess.run([sys.executable, "-X", "importtime", "-m", "medusa_onboard.daemon",
                        *args], cwd=REPO, capture_output=True, text=True, timeout=120)
    mods = {line.rsplit("|", 1)[-1].strip() for line in p.stderr.splitlines()
            if line.startswith("import time:") and "imported package" not in line}
    return p, mods


def top_level(mods: set[str]) -> set[str]:
    return {m.split(".")[0] for m in mods}


# ---------------------------------------------------------------------- start-up cost
@pytest.mark.parametrize("bad_flag", [False, True])
def test_help_and_a_bad_flag_import_only_the_standard_library(
    tmp_path: Path, bad_flag: bool
) -> None:
    if bad_flag:
        args = ("--config", str(VEHICLES / "follower.toml"), "--log-dir", str(MISSION))
    else:
        args = ("--help",)
    p, mods = daemon_imports(*args)
    if bad_flag:
        assert p.returncode == 2 and "--log-dir" in p.stderr
    else:
        assert p.returncode == 0, p.stderr
        assert "--gcs-port PORT" in p.stdout and "--port-base B" in p.stdout
    assert not top_level(mods) & HEAVY, sorted(top_level(mods) & HEAVY)
    ours = {m for m in mods if m.startswith("medusa_onboard")}
    assert ours <= {"medusa_onboard", "medusa_onboard.daemon", "medusa_onboard.daemon.cli",
                    "medusa_onboard.daemon.exit_codes",
                    "medusa_onboard.daemon.profiles"}, sorted(ours)


def test_a_config_error_stops_before_the_links_and_the_run_are_imported(
    tmp_path: Path,
) -> None:
    cfg = write_config(tmp_path, "follower", link_timeout=-1.0)
    p, mods = daemon_imports("--config", str(cfg), "--log-dir", str(tmp_path / "logs"))
    assert p.returncode == 2
    assert f"configuration error: {cfg}: link_timeout" in p.stderr
    loaded = mods | top_level(mods)
    assert not loaded & RUN_ONLY, sorted(loaded & RUN_ONLY)


def test_the_console_script_is_the_cli() -> None:
    script = Path(sys.executable).with_name("medusa-onboard")
    p = subprocess.run([str(script), "--help"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith("usage: medusa-onboard") and "--gcs-port PORT" in p.stdout


# ---------------------------------------------------------------------- flags
FLAG_ERRORS = [
    (["--port-base", "70000"], f"--port-base: must be {PORT_LO}..{PORT_HI}"),
    (["--port-base", str(PORT_LO - 1)], f"--port-base: must be {PORT_LO}..{PORT_HI}"),
    (["--port-base", "0x"], "argument --port-base: invalid int value"),
    (["--gcs-port", "0"], "--gcs-port: must be 1..65535"),
    (["--gcs-port", "65536"], "--gcs-port: must be 1..65535"),
    (["--gcs-port", "udp"], "argument --gcs-port: invalid int value"),
    (["--profile", "simulated"], "argument --profile: invalid choice"),
    (["--config", "{missing}"], "--config: {missing}: no such file"),
    (["--config", "{tmp}"], "--config: {tmp}: not a file"),
    (["--mission", "{missing}"], "--mission: {missing}: no such file"),
    (["--log-dir", "{file}"], "--log-dir: {file}: exists and is not a folder"),
    (["--log-dir", "{file}/logs"], "--log-dir: {file}/logs: cannot be created, {file} is not"),
    (["--log-dir", "/sys"], "--log-dir: /sys: folder not writable"),  # root cannot either
    (["--log-dir", "/sys/medusa/logs"], "--log-dir: /sys/medusa/logs: cannot be created in /sys"),
]


@pytest.mark.parametrize(("extra", "message"), FLAG_ERRORS)
def test_a_bad_flag_exits_2_naming_the_flag_before_anything(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], message: str
) -> None:
    cfg = write_config(tmp_path, "follower")
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder\n")
    names = {"{missing}": str(tmp_path / "missing.toml"), "{tmp}": str(tmp_path),
             "{file}": str(a_file)}

    def fill(text: str) -> str:
        for k, v in names.items():
            text = text.replace(k, v)
        return text

    logs = tmp_path / "logs"
    code = cli.main(["--config", str(cfg), "--log-dir", str(logs), *map(fill, extra)])
    assert code == cli.EXIT_CONFIG
    err = capsys.readouterr().err
    assert "usage: medusa-onboard" in err
    assert f"medusa-onboard: error: {fill(message)}" in err, err
    assert "configuration error" not in err
    assert not logs.exists()


def test_flags_are_checked_before_the_config_is_read(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = write_config(tmp_path, "follower", link_timeout=-1.0)
    code = cli.main(["--config", str(cfg), "--gcs-port", "0", "--log-dir", str(tmp_path)])
    assert code == cli.EXIT_CONFIG
    err = capsys.readouterr().err
    assert "--gcs-port" in err and "link_timeout" not in err


def test_help_exits_0(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["--help"]) == cli.EXIT_OK
    assert "--log-dir" in capsys.readouterr().out


def test_port_flag_bounds_come_from_the_configs_and_hold_the_whole_run(tmp_path: Path) -> None:
    assert (PORT_LO, PORT_HI) == (1024, 65000)  # HilConfig.base_port; the block fits below
    assert RUN_PORTS == 40 and PORT_HI + RUN_PORTS - 1 <= 65535
    assert gcs_port_range() == (1, 65535)
    parser = cli.build_parser()
    leader3 = str(VEHICLES / "leader3.toml")
    for flag, lo, hi in (("--port-base", PORT_LO, PORT_HI), ("--gcs-port", 1, 65535)):
        for value, ok in ((lo - 1, False), (lo, True), (hi, True), (hi + 1, False)):
            args = parser.parse_args(["--config", leader3, flag, str(value),
                                      "--log-dir", str(tmp_path)])
            problem = cli.check_args(args)
            assert (problem is None) == ok, (flag, value, problem)
            if ok:  # what the flag check lets through, the config accepts
                s = load_vehicle_config(leader3, "sim", args.port_base, None, args.gcs_port)
                assert all(1 <= p <= 65535 for p in s.ports.all())


# ---------------------------------------------------------------------- --gcs-port
def test_gcs_port_replaces_only_the_targets_port(tmp_path: Path) -> None:
    plain = load_vehicle_config(VEHICLES / "follower.toml", "sim")
    s = load_vehicle_config(VEHICLES / "follower.toml", "sim", gcs_port=23456)
    assert s.gcs.targets == (("127.0.0.1", 23456),)
    assert s.gcs.local == plain.gcs.local and s.vehicle == plain.vehicle
    hw = load_vehicle_config(VEHICLES / "leader2.toml", "hardware", gcs_port=23456)
    assert hw.gcs.targets == (("192.168.1.100", 23456),) and hw.gcs.local == ("0.0.0.0", 0)
    cfg = write_config(tmp_path, "leader3", gcs={"follow_port_base": True})
    fb = load_vehicle_config(cfg, "sim", port_base=31000, gcs_port=23456)
    assert fb.gcs.targets == (("127.0.0.1", 23456),)  # instead of B + 4
    assert fb.gcs.local == ("127.0.0.1", sim_ports(31000, 3).gcs_local)


def test_more_ground_stations_get_the_telemetry_and_a_bad_one_is_named(tmp_path: Path) -> None:
    cfg = write_config(tmp_path, "leader3", gcs={"also": ["10.0.0.7:14551"]})
    s = load_vehicle_config(cfg, "sim", gcs_port=23456)
    assert s.gcs.targets == (("127.0.0.1", 23456), ("10.0.0.7", 14551))
    bad = write_config(tmp_path, "leader2", gcs={"also": ["10.0.0.7"]})
    with pytest.raises(ConfigError, match=r"profile\.sim\.gcs\.also.*not 'host:port'"):
        load_vehicle_config(bad, "sim")


def test_gcs_port_with_the_gcs_link_disabled_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = write_config(tmp_path, "follower", gcs={"enabled": False})
    code = cli.main(["--config", str(cfg), "--gcs-port", "23456",
                     "--log-dir", str(tmp_path / "logs")])
    assert code == cli.EXIT_CONFIG
    err = capsys.readouterr().err
    assert f"configuration error: {cfg}: --gcs-port: the GCS link is disabled" in err
    assert "profile.sim.gcs.enabled" in err
    assert not (tmp_path / "logs").exists()


# ---------------------------------------------------------------------- config errors
@pytest.mark.parametrize(("changes", "key"), [
    ({"sysid": 2}, "role"),
    ({"modem": {"kind": "simulated", "world_port": 5}}, "profile.sim.modem.world_port"),
    ({"modem": {"kind": "simulated", "frame_perio": 0.1}}, "profile.sim.modem.frame_perio"),
    ({"modem": {"kind": "serial"}}, "profile.sim.modem.kind"),
    ({"gcs": {"port": 0}}, "profile.sim.gcs.port"),
    ({"radio": {"kind": "relay"}}, "profile.sim.radio"),
    ({"mission": "nowhere.toml"}, "nowhere.toml"),
])
def test_config_errors_name_the_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], changes: dict, key: str
) -> None:
    cfg = write_config(tmp_path, "follower", **changes)
    code = cli.main(["--config", str(cfg), "--log-dir", str(tmp_path / "logs")])
    assert code == cli.EXIT_CONFIG
    err = capsys.readouterr().err
    assert "configuration error" in err and key in err
    assert not (tmp_path / "logs").exists()  # nothing opened before the config is valid


def test_mission_errors_name_the_mission_file_and_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mission = tmp_path / "m.toml"
    mission.write_text(f'extends = "{MISSION}"\n[follower.core]\nkhp = 0.1\n')
    cfg = write_config(tmp_path, "follower")
    code = cli.main(["--config", str(cfg), "--mission", str(mission),
                     "--log-dir", str(tmp_path / "logs")])
    assert code == cli.EXIT_CONFIG
    err = capsys.readouterr().err
    assert str(mission) in err and "follower.core.khp" in err


def test_port_base_is_refused_for_the_hardware_profile(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    code = cli.main(["--config", str(VEHICLES / "leader2.toml"), "--profile", "hardware",
                     "--port-base", "30000", "--log-dir", str(tmp_path / "logs")])
    assert code == cli.EXIT_CONFIG
    assert "--port-base: only for the sim profile" in capsys.readouterr().err
    assert not (tmp_path / "logs").exists()


# ---------------------------------------------------------------------- vehicle configs
@pytest.mark.parametrize("name", ["follower", "leader2", "leader3"])
@pytest.mark.parametrize("profile", ["sim", "hardware"])
def test_shipped_vehicle_configs_load(name: str, profile: str) -> None:
    s = load_vehicle_config(VEHICLES / f"{name}.toml", profile)
    assert s.mission.resolve() == (REPO / "configs/missions/paper_lawnmower.toml").resolve()
    assert (s.radio is not None) == (s.role == "leader")
    if profile == "sim":
        assert s.lockstep and s.vehicle.kind == "hil" and s.modem.kind == "simulated"
        assert s.modem.world_port == s.vehicle.base_port + 2
        assert (s.ports.hil_world, s.ports.hil_vehicle) == hil_ports(s.vehicle.base_port,
                                                                     s.sysid)
        if s.radio is not None:
            assert s.radio.peers == (("127.0.0.1", s.vehicle.base_port + 3),)
        assert s.gcs.targets == (("127.0.0.1", 14550),)
    else:
        assert s.vehicle.kind == "hardware" and s.modem.kind == "serial"
        assert s.control_rate == 10.0


def test_port_base_moves_every_sim_port_but_not_the_gcs() -> None:
    s = load_vehicle_config(VEHICLES / "leader3.toml", "sim", port_base=31000)
    assert s.vehicle.base_port == 31000 and s.modem.world_port == 31002
    assert s.radio.local == ("127.0.0.1", 31033)
    assert s.radio.peers == (("127.0.0.1", 31003),)
    assert s.gcs.targets == (("127.0.0.1", 14550),)


@given(st.integers(1024, 64_900), st.integers(100, 30_000))
def test_runs_whose_bases_differ_by_100_never_share_a_port(b1: int, gap: int) -> None:
    b2 = b1 + gap
    assume(b2 <= 65_000)

    def run_ports(b: int) -> list[int]:
        ps = [sim_ports(b, s) for s in (1, 2, 3)]
        shared = {ps[0].acoustic_world, ps[0].radio_relay, ps[0].gcs_monitor}
        own = [p for x in ps for p in (x.hil_world, x.hil_vehicle, x.radio, x.gcs_local)]
        assert len(set(own)) == len(own) and not shared & set(own)
        assert all(p.acoustic_world == ps[0].acoustic_world for p in ps)
        assert max(own) < b + RUN_PORTS
        return [*own, *shared]

    p1, p2 = run_ports(b1), run_ports(b2)
    assert not set(p1) & set(p2)


def test_estimate_columns_are_the_simulators() -> None:
    from medusa_onboard.roles.follower_telemetry import ESTIMATE_COLUMNS as CORE_COLUMNS
    from sitl.results.scoring import RANGE_COLUMNS as SIM_RANGE_COLUMNS
    from sitl.results.scoring import TRUTH_RANGE_COLUMNS

    assert ESTIMATE_COLUMNS == CORE_COLUMNS
    assert [c for c in SIM_RANGE_COLUMNS if c not in TRUTH_RANGE_COLUMNS] == RANGE_COLUMNS
