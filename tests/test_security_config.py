"""The vehicle config's ``[security]`` table and the daemon's ``--keys DIR`` flag.

In process: the config is resolved (:func:`load_vehicle_config`) or the CLI run up to the
configuration check (``cli.main``), which opens nothing when it refuses.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from test_daemon import VEHICLES, write_config

from medusa_onboard.common.config import ConfigError
from medusa_onboard.daemon import cli
from medusa_onboard.daemon.vehicle_config import load_vehicle_config, with_signing_state
from medusa_onboard.links.signing import fleet_key_path, vehicle_key_path, write_key_file


def _keys(folder: Path, sysids: tuple[int, ...] = (1, 2, 3)) -> dict[str, bytes]:
    folder.mkdir(parents=True, exist_ok=True)
    out = {"fleet": write_key_file(fleet_key_path(folder))}
    for i in sysids:
        out[f"vehicle-{i}"] = write_key_file(vehicle_key_path(folder, i))
    return out


def test_security_paths_are_relative_to_the_config_file(tmp_path: Path) -> None:
    keys = _keys(tmp_path / "keys")
    cfg = write_config(tmp_path, "leader2", security={
        "command_key": "keys/vehicle-2.key", "fleet_key": "keys/fleet.key",
        "state_dir": "state"})
    s = load_vehicle_config(cfg, "sim")
    assert s.command_key == keys["vehicle-2"] and s.fleet_key == keys["fleet"]
    assert s.command_key_file == tmp_path / "keys" / "vehicle-2.key"
    assert s.signing_state == tmp_path / "state"
    assert with_signing_state(s, tmp_path / "logs").signing_state == tmp_path / "state"
    assert "fleet.key" in s.summary()["security"]["fleet_key"]
    assert keys["fleet"].hex() not in str(s.summary())  # files, never keys, in the log


def test_without_security_nothing_is_signed_and_the_state_goes_to_the_log_folder(
        tmp_path: Path) -> None:
    s = load_vehicle_config(VEHICLES / "leader3.toml", "sim")
    assert s.command_key is None and s.fleet_key is None and s.signing_state is None
    assert with_signing_state(s, tmp_path).signing_state == tmp_path


def test_keys_folder_replaces_both_key_files(tmp_path: Path) -> None:
    keys = _keys(tmp_path / "k")
    cfg = write_config(tmp_path, "leader3", security={"command_key": "elsewhere.key"})
    s = load_vehicle_config(cfg, "sim", keys=tmp_path / "k")
    assert s.command_key == keys["vehicle-3"] and s.fleet_key == keys["fleet"]
    f = load_vehicle_config(VEHICLES / "follower.toml", "sim", keys=tmp_path / "k")
    assert f.command_key == keys["vehicle-1"] and f.fleet_key is None  # no radio


@pytest.mark.parametrize(("security", "key", "reason"), [
    ({"command_key": "missing.key"}, "security.command_key", "missing.key: key file not found"),
    ({"fleet_key": "bad.key"}, "security.fleet_key", "bad.key: not a key"),
    ({"fleet_key": "short.key"}, "security.fleet_key", "short.key: key is 3 bytes"),
    ({"command_kee": "x"}, "security.command_kee", "Extra inputs"),
])
def test_bad_key_files_are_config_errors_naming_file_key_and_reason(
        tmp_path: Path, security: dict, key: str, reason: str) -> None:
    (tmp_path / "bad.key").write_text("not hex at all\n")
    (tmp_path / "short.key").write_text("abcdef\n")
    for name in ("bad.key", "short.key"):
        (tmp_path / name).chmod(0o600)
    cfg = write_config(tmp_path, "leader2", security=security)
    with pytest.raises(ConfigError) as e:
        load_vehicle_config(cfg, "sim")
    assert e.value.file == str(cfg) and e.value.key == key and reason in e.value.reason


def test_the_follower_has_no_fleet_key(tmp_path: Path) -> None:
    _keys(tmp_path / "keys")
    cfg = write_config(tmp_path, "follower", security={"fleet_key": "keys/fleet.key"})
    with pytest.raises(ConfigError, match="security.fleet_key: the follower has no surface"):
        load_vehicle_config(cfg, "sim")


def test_keys_flag_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = write_config(tmp_path, "leader2")
    logs = tmp_path / "logs"
    assert cli.main(["--config", str(cfg), "--keys", str(tmp_path / "none"),
                     "--log-dir", str(logs)]) == cli.EXIT_CONFIG
    assert "--keys: " in capsys.readouterr().err
    _keys(tmp_path / "k", sysids=(1, 3))  # no vehicle-2.key
    assert cli.main(["--config", str(cfg), "--keys", str(tmp_path / "k"),
                     "--log-dir", str(logs)]) == cli.EXIT_CONFIG
    err = capsys.readouterr().err
    assert f"configuration error: {cfg}: --keys: " in err and "vehicle-2.key" in err
    assert not logs.exists()


# ---------------------------------------------------------------- the daemon at start
def _events(log: Path) -> list[dict]:
    import json

    return [json.loads(s) for s in log.read_text().splitlines()]


def test_a_broken_radio_state_file_is_set_aside_and_the_daemon_goes_on(
        tmp_path: Path, port_base: int, udp_port) -> None:
    import socket

    keys = tmp_path / "keys"
    _keys(keys)
    logs = tmp_path / "logs"
    logs.mkdir()
    state = logs / "leader2.radio.rx-signing.json"
    state.write_text("{torn")
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))  # the GCS port is taken: the daemon stops after the radio
    try:
        cfg = write_config(tmp_path, "leader2", gcs={"local_port": busy.getsockname()[1]})
        code = cli.main(["--config", str(cfg), "--port-base", str(port_base), "--gcs-port",
                         str(udp_port()), "--log-dir", str(logs), "--keys", str(keys)])
    finally:
        busy.close()
    assert code == cli.EXIT_LINK_START  # the GCS port, not the state file
    (aside,) = logs.glob("leader2.radio.rx-signing.json.corrupt-*")
    assert aside.read_text() == "{torn"  # kept for a post-mortem
    ev = _events(logs / "leader2.log")
    (warn,) = [e for e in ev if e.get("event") == "security" and e.get("set_aside")]
    assert warn["level"] == "warning" and warn["set_aside"] == str(aside)
    assert "not a signing state file" in warn["msg"]


def test_an_unsigned_radio_is_a_warning_at_start(
        tmp_path: Path, port_base: int, udp_port) -> None:
    import socket

    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))  # the GCS port is taken: the daemon stops after the radio
    try:
        cfg = write_config(tmp_path, "leader3", gcs={"local_port": busy.getsockname()[1]})
        code = cli.main(["--config", str(cfg), "--port-base", str(port_base), "--gcs-port",
                         str(udp_port()), "--log-dir", str(tmp_path / "logs")])
    finally:
        busy.close()
    assert code == cli.EXIT_LINK_START
    ev = _events(tmp_path / "logs" / "leader3.log")
    (warn,) = [e for e in ev if e.get("event") == "security" and "radio_signed" in e]
    assert warn["level"] == "warning" and warn["radio_signed"] is False
    assert "unsigned" in warn["msg"]


def test_replay_state_in_the_default_logs_of_the_current_folder_is_a_warning(
        tmp_path: Path, port_base: int, udp_port, monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 16 item 14: the state lived in ./logs of whatever folder the daemon started
    in, silently. Now it is made absolute and, when it is that default, said at start."""
    import socket

    keys = tmp_path / "keys"
    _keys(keys)
    work = tmp_path / "somewhere"
    work.mkdir()
    monkeypatch.chdir(work)
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))  # the GCS port is taken: the daemon stops after the radio
    try:
        cfg = write_config(tmp_path, "leader3", gcs={"local_port": busy.getsockname()[1]})
        code = cli.main(["--config", str(cfg), "--port-base", str(port_base), "--gcs-port",
                         str(udp_port()), "--keys", str(keys)])
    finally:
        busy.close()
    assert code == cli.EXIT_LINK_START
    ev = _events(work / "logs" / "leader3.log")
    (warn,) = [e for e in ev if e.get("event") == "security" and "state_dir" in e]
    assert warn["level"] == "warning" and warn["state_dir"] == str((work / "logs").resolve())
    (conf,) = [e for e in ev if e.get("event") == "config"]
    assert conf["settings"]["security"]["state_dir"] == str((work / "logs").resolve())
