"""The run folder of ``medusa-sitl run`` survives what happens to the orchestrator: a
SIGKILL leaves no world or daemon behind (within 5 s) and a ``modes.csv``, and each daemon
logs its stop even when the death signal comes more than once (it does, once per thread of
the orchestrator that dies after another); a full disk ends in one line naming the process
and the file, exit 5. Real processes, real UDP on 127.0.0.1, a real 64 KiB tmpfs (root
only: skipped with the reason otherwise)."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import MISSIONS, VEHICLES, free_port_base, free_udp_port, medusa_sitl_argv

from sitl.multiprocess.tables import read_modes
from sitl.results.outputs import EXIT_OUTPUT

PAPER = MISSIONS / "paper_lawnmower.toml"


def _argv(out: Path, *extra: str) -> list[str]:
    return [*medusa_sitl_argv(), "run", str(PAPER), "--out", str(out), "--port-base",
            str(free_port_base()), "--gcs-port", str(free_udp_port()), "--vehicles",
            str(VEHICLES), "--no-figures", "--quiet", *extra]


def _processes_of(out: Path) -> list[int]:
    """Pids whose command line names the run folder (the world and the daemons)."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        with contextlib.suppress(OSError):
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
            if state != "Z" and any(str(out).encode() in c for c in cmd):
                found.append(int(pid))
    return found


def test_a_sigkilled_orchestrator_leaves_no_process_and_a_modes_csv(tmp_path: Path) -> None:
    out = tmp_path / "run"
    p = subprocess.Popen(_argv(out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not all(
                read_modes(out / "logs" / f"{n}.modes.csv") for n in ("follower", "leader2",
                                                                       "leader3")):
            time.sleep(0.2)
        time.sleep(2.5)  # the orchestrator merges modes.csv every second
        children = [pid for pid in _processes_of(out) if pid != p.pid]
        assert len(children) == 4, children
        p.send_signal(signal.SIGKILL)
        p.wait(10)
        t_kill = time.monotonic()
        while _processes_of(out) and time.monotonic() - t_kill < 5.0:
            time.sleep(0.1)
        assert _processes_of(out) == [], "a world or daemon outlived the orchestrator by 5 s"
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    rows = read_modes(out / "modes.csv")
    assert {r[1] for r in rows} == {1, 2, 3}  # every vehicle's initial mode at least
    assert [r[0] for r in rows] == sorted(r[0] for r in rows)
    for name in ("follower", "leader2", "leader3"):  # each daemon stopped by SIGTERM: exit 0
        assert "stop: exit 0" in (out / "logs" / f"{name}.stderr.log").read_text()



@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_daemon_signalled_again_and_again_still_logs_its_stop_and_exits_0(
        tmp_path: Path, sig: signal.Signals) -> None:
    """The same signal every 2 ms from start-up on until the daemon is gone (as the death
    signal of a SIGKILLed orchestrator can come twice): the first one stops it, the others
    change nothing; the stop line names the first, exit 0."""
    logs = tmp_path / "logs"
    with (tmp_path / "stderr.log").open("wb") as err:
        p = subprocess.Popen([str(Path(sys.executable).parent / "medusa-onboard"), "--config",
                              str(VEHICLES / "follower.toml"), "--port-base",
                              str(free_port_base()), "--gcs-port", str(free_udp_port()),
                              "--log-dir", str(logs)], stdout=subprocess.DEVNULL, stderr=err)
    log = logs / "follower.log"
    try:
        deadline = time.monotonic() + 30
        while not (log.exists() and '"event": "start"' in log.read_text()):
            assert time.monotonic() < deadline and p.poll() is None, "the daemon did not start"
            time.sleep(0.05)
        deadline = time.monotonic() + 10
        while p.poll() is None and time.monotonic() < deadline:
            p.send_signal(sig)
            time.sleep(0.002)
    finally:
        if p.poll() is None:
            p.kill()
    code = p.wait()
    assert code == 0, f"exit {code} (-N: killed by signal N; -9: still there after 10 s)"
    stop = json.loads(log.read_text().splitlines()[-1])
    assert (stop["event"], stop["exit_code"], stop["reason"]) == (
        "stop", 0, f"{sig.name} received")
    assert f"stop: exit 0 ({sig.name} received)" in (tmp_path / "stderr.log").read_text()

@pytest.fixture
def tiny_disk(tmp_path: Path) -> Iterator[Path]:
    """A 64 KiB tmpfs mounted on a fresh folder (unmounted after)."""
    where = tmp_path / "tiny"
    where.mkdir()
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(where)],
                       capture_output=True, text=True)
    if p.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {p.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def test_a_full_disk_is_one_line_naming_process_and_file_and_exit_5(tiny_disk: Path) -> None:
    out = tiny_disk / "run"
    p = subprocess.run(_argv(out), capture_output=True, text=True, timeout=120)
    assert p.returncode == EXIT_OUTPUT, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert re.match(rf"medusa-sitl: (world: )?cannot write {re.escape(str(out))}/\S+: No space "
                    "left on device", lines[0]), lines[0]  # the process, then the file
    assert "Traceback" not in p.stderr


def test_simulate_on_a_full_disk_names_the_file(tiny_disk: Path) -> None:
    big = tiny_disk / "fill"
    with contextlib.suppress(OSError), big.open("wb") as f:
        f.write(b"\0" * 128 * 1024)
    out = tiny_disk / "sim"
    p = subprocess.run([*medusa_sitl_argv(), "simulate", str(PAPER), "--out", str(out),
                        "--quiet", "--no-figures"], capture_output=True, text=True, timeout=120)
    assert p.returncode == EXIT_OUTPUT, p.stderr
    assert p.stderr.strip().splitlines() == [
        f"medusa-sitl: cannot write {out / 'mission.toml'}: No space left on device"]
