"""``medusa-onboard --profile hardware`` with an EvoLogics modem, as a real process.

The follower's hardware profile with its modem replaced by ``kind = "evologics"`` on the
scripted AT modem of test_evologics_driver (TCP on 127.0.0.1) and its vehicle port a real
pty. A modem that reads back another sound speed than the config's makes the daemon exit
with the config code (2), the message naming the setting and both values; a modem nobody
answers at is a link failure at start (3).
"""

from __future__ import annotations

import asyncio
import os
import socket
import sys
import tomllib
import tty
from pathlib import Path

from conftest import VEHICLES
from test_daemon import to_toml
from test_evologics_driver import ScriptedModem

from medusa_onboard.daemon.exit_codes import EXIT_CONFIG, EXIT_LINK_START

REPO = Path(__file__).resolve().parents[1]


def hardware_config(tmp: Path, vehicle_port: str, modem_port: int) -> Path:
    data = tomllib.loads((VEHICLES / "follower.toml").read_text())
    data["mission"] = str((VEHICLES / data["mission"]).resolve())
    hw = data["profile"]["hardware"]
    hw["vehicle"]["port"] = vehicle_port
    hw["modem"] = {"kind": "evologics", "host": "127.0.0.1", "port": modem_port,
                   "local_address": 1, "sound_speed": 1500, "reopen_initial": 0.1,
                   "connect_timeout": 1.0}
    del hw["gcs"]
    path = tmp / "follower.toml"
    path.write_text(to_toml(data))
    return path


async def run_daemon(config: Path, log_dir: Path) -> tuple[int, str]:
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "medusa_onboard.daemon", "--config", str(config), "--profile",
        "hardware", "--log-dir", str(log_dir), cwd=REPO, stdout=asyncio.subprocess.DEVNULL,
        stderr=asyncio.subprocess.PIPE, env={**os.environ, "PYTHONPATH": str(REPO)})
    _, err = await asyncio.wait_for(proc.communicate(), 60)
    assert proc.returncode is not None
    return proc.returncode, err.decode()


def test_a_modem_with_other_settings_stops_the_daemon_with_the_config_code(
        tmp_path: Path) -> None:
    async def body() -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        modem = ScriptedModem()
        modem.stubborn["CA"] = "1450"
        server, port = await modem.serve_tcp()
        try:
            cfg = hardware_config(tmp_path, os.ttyname(slave), port)
            code, err = await run_daemon(cfg, tmp_path / "logs")
        finally:
            server.close()
            os.close(master)
            os.close(slave)
        assert code == EXIT_CONFIG, err
        assert "sound speed" in err and "modem.sound_speed" in err
        assert "AT!CA1500" in err and "'1450'" in err
        assert modem.settings["AL"] == "1"  # it got as far as the modem

    asyncio.run(body())


def test_no_modem_at_the_address_is_a_link_failure_at_start(tmp_path: Path) -> None:
    async def body() -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        with socket.socket() as s:  # a port nobody listens on
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        try:
            code, err = await run_daemon(hardware_config(tmp_path, os.ttyname(slave), port),
                                         tmp_path / "logs")
        finally:
            os.close(master)
            os.close(slave)
        assert code == EXIT_LINK_START, err
        assert "127.0.0.1" in err

    asyncio.run(body())
