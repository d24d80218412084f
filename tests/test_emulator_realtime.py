"""``medusa-sitl emulate``: two emulated modems in real time, real TCP hosts exchanging IMs."""

from __future__ import annotations

import os
import select
import socket
import subprocess
import sys
import time
import tty
from pathlib import Path

import pytest
from emulator_host import AtHost as Host

from medusa_onboard.links.modem.evologics import at

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "configs/missions/paper_lawnmower.toml"


def _free_pair() -> int:
    """A port p with p and p + 1 free on 127.0.0.1 (TCP) just now."""
    for _ in range(50):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            p = s.getsockname()[1]
        if p >= 65535:
            continue
        try:
            with socket.socket() as s2:
                s2.bind(("127.0.0.1", p + 1))
            return p
        except OSError:
            continue
    raise RuntimeError("no two consecutive free ports")


@pytest.fixture
def emulator():
    procs = []

    def start(*extra: str) -> tuple[int, int]:
        port = _free_pair()
        p = subprocess.Popen(
            [sys.executable, "-m", "sitl.cli", "emulate", str(MISSION), "--at", "0,0",
             "--at", "120,90,5", "--port", str(port), *extra],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
        procs.append(p)
        line = p.stdout.readline().decode()
        assert line == f"ready {port} {port + 1}\n", line + p.stderr.read().decode()
        return port, port + 1

    yield start
    for p in procs:
        p.terminate()
        _, err = p.communicate(timeout=5)
        assert p.returncode == 0, err


def test_two_hosts_exchange_ims_both_ways(emulator) -> None:
    p1, p2 = emulator()
    h1, h2 = Host(p1), Host(p2)
    h1.send(at.SendIm(2, b"hello\r\n, two", "ack"))
    got1 = h1.until(lambda g: at.ImReport("DELIVERED", "IM", 2) in g)
    assert got1[0] == at.Ok("")
    (rx,) = [x for x in h2.until(lambda g: any(isinstance(x, at.RecvIm) for x in g))
             if isinstance(x, at.RecvIm)]
    assert (rx.src, rx.dst, rx.flag, rx.data) == (1, 2, "ack", b"hello\r\n, two")
    h2.send(at.SendIm(1, b"and back", "noack"))
    got = h1.until(lambda g: any(isinstance(x, at.RecvIm) for x in g))
    assert [x.data for x in got if isinstance(x, at.RecvIm)] == [b"and back"]
    h1.send(b"AT?T\n")
    (ptime,) = h1.until(lambda g: len(g) == 1)
    dist = (120**2 + 90**2 + 5**2) ** 0.5  # the 3-D distance: 150.08 m
    assert int(ptime.text) == pytest.approx(dist / 1500.0 * 1e6, abs=3000)  # + 0.2 m noise


def test_ims_on_the_modem_clock_in_real_time(emulator) -> None:
    """The follower's host reads its modem's clock, schedules an IMS 0.3 s ahead on it:
    the SENDEND stamp is that instant exactly, whatever the host's timing."""
    p1, p2 = emulator("--host-latency-ms", "30")
    h1, h2 = Host(p1), Host(p2)
    h1.send(b"AT@ZX1\n")
    h1.send(b"AT?CLOCK\n")
    ok, clock = h1.until(lambda g: len(g) == 2)
    t_tx = int(clock.text) + 300_000
    h1.send(at.SendIms(2, b"sync", t_tx))
    got = h1.until(lambda g: any(isinstance(x, at.SendEnd) for x in g))
    (end,) = [x for x in got if isinstance(x, at.SendEnd)]
    assert at.transmission_start_us(end) == t_tx and end.kind == "ims"
    got2 = h2.until(lambda g: any(isinstance(x, at.RecvIms) for x in g))
    assert [x.data for x in got2 if isinstance(x, at.RecvIms)] == [b"sync"]


def test_reboot_drops_the_host_which_reconnects(emulator) -> None:
    p1, _ = emulator()
    h1 = Host(p1)
    h1.send(b"AT!AL5\n")
    h1.until(lambda g: g == [at.Ok("")])
    h1.send(b"ATZ0\n")
    with pytest.raises(ConnectionResetError):
        h1.until(lambda g: False, timeout=3.0)
    deadline = time.monotonic() + 10.0
    t_reboot = time.monotonic()
    while True:  # boot_time (3 s by default): refused (or reset) until then, as a host sees
        try:
            h1 = Host(p1)
            h1.send(b"AT?AL\n")
            got = h1.until(lambda g: len(g) == 1)
            break
        except (ConnectionRefusedError, ConnectionResetError):
            assert time.monotonic() < deadline
            time.sleep(0.2)
    assert got == [at.Value("1")]  # its power-up address
    assert time.monotonic() - t_reboot > 2.5  # nobody answered during the boot


def test_a_modem_also_on_a_pty(emulator, tmp_path) -> None:
    """``--pty-dir``: modem k is also a serial device (a real pty) at DIR/modem<k>; a host
    on it ends its lines with CR, as on the S2C's serial port."""
    emulator("--pty-dir", str(tmp_path))
    fd = os.open(tmp_path / "modem2", os.O_RDWR | os.O_NOCTTY)
    try:
        tty.setraw(fd)
        os.write(fd, b"AT?AL\r")
        framer = at.OutputFramer()
        framer.expect_value = True
        got: list = []
        deadline = time.monotonic() + 5.0
        while not got and time.monotonic() < deadline:
            ready, _, _ = select.select([fd], [], [], 0.5)
            if ready:
                got += framer.feed(os.read(fd, 1024))
        assert got == [at.Value("2")]
    finally:
        os.close(fd)
