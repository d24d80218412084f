"""``medusa-monitor`` in a real terminal: tmux (its own server socket per test) running the
dashboard on a live ``medusa-sitl run`` of the short mission, read with ``capture-pane`` and
driven with ``send-keys``. Every wait polls the screen with a deadline."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from conftest import (
    VEHICLES,
    free_port_base,
    free_udp_port,
    medusa_sitl_argv,
    short_mission,
    stop_process_group,
)

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.signing import vehicle_key_path
from medusa_onboard.links.tlog import read_tlog

TMUX = shutil.which("tmux")
pytestmark = pytest.mark.skipif(TMUX is None, reason="tmux is not installed (.ci/run installs it)")
MONITOR = [sys.executable, "-m", "medusa_onboard.monitor.cli"]
VEHICLE_ROW = re.compile(r"^\s*(\d+)\s+(follower|leader)\s+(\S+)", re.M)


class Tmux:
    """A tmux server of its own (``-L``) with one session running a command."""

    def __init__(self, command: list[str], cwd: Path, width: int = 200, height: int = 50) -> None:
        self.socket = f"medusa-test-{uuid.uuid4().hex[:8]}"
        # COLUMNS / LINES inherited from a terminal would override the pane's size (rich)
        shell = "env -u COLUMNS -u LINES " + " ".join(_quote(a) for a in command)
        self._tmux("new-session", "-d", "-s", "t", "-x", str(width), "-y", str(height),
                   "-c", str(cwd), f"{shell}; echo EXIT=$?; sleep 600")

    def _tmux(self, *args: str) -> str:
        return subprocess.run([TMUX, "-L", self.socket, *args], capture_output=True, text=True,
                              timeout=10, check=True).stdout

    def screen(self) -> str:
        return self._tmux("capture-pane", "-p", "-t", "t")

    def keys(self, *keys: str) -> None:
        self._tmux("send-keys", "-t", "t", *keys)

    def wait_for(self, what: str, ok: Callable[[str], bool], timeout: float) -> str:
        """The screen once ``ok(screen)``; fails with the last screen after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while True:
            text = self.screen()
            if ok(text):
                return text
            if time.monotonic() > deadline:
                pytest.fail(f"{what}: not on screen within {timeout} s; last screen:\n{text}")
            time.sleep(0.3)

    def kill(self) -> None:
        subprocess.run([TMUX, "-L", self.socket, "kill-server"], capture_output=True, timeout=10)


def _quote(a: str) -> str:
    return a if re.fullmatch(r"[\w./:=,+-]+", a) else "'" + a.replace("'", "'\\''") + "'"


def vehicles_on(screen: str) -> dict[int, tuple[str, str]]:
    """{sysid: (type, mode)} of the vehicle table's rows on the screen."""
    return {int(i): (kind, mode) for i, kind, mode in VEHICLE_ROW.findall(screen)}


def three_vehicles(screen: str) -> bool:
    v = vehicles_on(screen)
    return v.get(1, ("",))[0] == "follower" and all(v.get(i, ("",))[0] == "leader"
                                                     for i in (2, 3))


def _mission(folder: Path) -> Path:
    path = folder / "short.toml"
    path.write_text(short_mission("monitor"))
    return path


def test_sitl_run_monitor_shows_the_vehicles_and_the_run_goes_on_when_closed(
        tmp_path: Path) -> None:
    out = tmp_path / "run"
    argv = [*medusa_sitl_argv(), "run", str(_mission(tmp_path)), "--out", str(out),
            "--port-base", str(free_port_base()), "--gcs-port", str(free_udp_port()),
            "--vehicles", str(VEHICLES), "--speed", "3", "--monitor"]
    tmux = Tmux(argv, tmp_path)
    try:
        screen = tmux.wait_for("the three vehicles", three_vehicles, timeout=60)
        assert f"udpin:127.0.0.1:{argv[argv.index('--gcs-port') + 1]}" in screen
        assert "commands" in screen
        assert "depth [m]" in screen  # the column (a surface mission: "-" in it)
        tmux.keys("q")  # close the monitor: the run goes on and prints its results at the end
        screen = tmux.wait_for("the run's exit", lambda s: "EXIT=" in s, timeout=110)
        assert "EXIT=0" in screen and "outputs in" in screen, screen
    finally:
        tmux.kill()
    assert (out / "metrics.json").exists()
    mav = mavlink.MAVLink(None)
    heard = {mav.decode(bytearray(f)).get_srcSystem() for _, f in read_tlog(out / "monitor.tlog")}
    assert heard == {1, 2, 3}  # what the monitor saw until it was closed, recorded


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict]:
    """A ``medusa-sitl run`` of the short mission at 2x real time and the monitor on its
    GCS port in tmux, with the run's keys (``RUN/keys``, written before any daemon starts)."""
    folder = tmp_path_factory.mktemp("live")
    port = free_udp_port()
    out = folder / "run"
    run = subprocess.Popen([*medusa_sitl_argv(), "run", str(_mission(folder)), "--out",
                            str(out), "--port-base", str(free_port_base()), "--gcs-port",
                            str(port), "--vehicles", str(VEHICLES), "--speed", "2", "--quiet"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           start_new_session=True)
    keys = out / "keys"
    deadline = time.monotonic() + 15
    while not vehicle_key_path(keys, 1).exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert vehicle_key_path(keys, 1).exists(), "medusa-sitl run wrote no RUN/keys"
    tmux = Tmux([*MONITOR, f"udpin:127.0.0.1:{port}", "--keys", str(keys), "--tlog",
                 str(folder / "monitor.tlog")], folder)
    try:
        yield {"tmux": tmux, "run": run}
    finally:
        tmux.kill()
        stop_process_group(run)


def send_hold(tmux: Tmux) -> None:
    """Select the follower, press h, confirm with y; once per session (a second call finds
    the command sent on screen)."""
    tmux.wait_for("the three vehicles", three_vehicles, timeout=60)
    if "[1] sent   HOLD" in tmux.screen():
        return
    for _ in range(3):  # the selection on the follower's row (the table is sorted by id)
        if "target: vehicle 1 " in tmux.screen():
            break
        tmux.keys("Up")
        time.sleep(0.5)
    tmux.wait_for("vehicle 1 selected", lambda s: "target: vehicle 1 " in s, timeout=5)
    tmux.keys("h")
    tmux.wait_for("the confirmation", lambda s: "Send HOLD to vehicle(s) 1?" in s, timeout=10)
    tmux.keys("y")
    tmux.wait_for("the command sent", lambda s: "[1] sent   HOLD" in s, timeout=10)


def test_monitor_sends_a_confirmed_hold_and_shows_the_ack(live: dict) -> None:
    tmux: Tmux = live["tmux"]
    send_hold(tmux)
    tmux.wait_for("the COMMAND_ACK", lambda s: "[1] ack    DO_PAUSE_CONTINUE: " in s,
                  timeout=10)


def test_after_the_hold_the_follower_shows_mode_hold(live: dict) -> None:
    tmux: Tmux = live["tmux"]
    send_hold(tmux)
    tmux.wait_for("the ACK accepted", lambda s: "DO_PAUSE_CONTINUE: ACCEPTED" in s,
                  timeout=15)
    tmux.wait_for("the follower in mode hold",
                  lambda s: vehicles_on(s).get(1, ("", ""))[1] == "hold", timeout=15)
