"""The lockstep shell: real emulator processes, a real world-side socket (the world's
AcousticLinkServer and channel, driven frame by frame here as the world does), real TCP
hosts on 127.0.0.1."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from emulator_host import AtHost as Host

from medusa_onboard.links.modem.evologics import at
from sitl.emulator import air, wire
from sitl.emulator.clock import ModemClock
from sitl.mission import load_mission
from sitl.multiprocess.acoustic_link import AcousticLinkServer
from sitl.physics.channel import AcousticChannel

ROOT = Path(__file__).resolve().parents[1]
PERIOD = 0.1
POSITIONS = {1: (0.0, 0.0, 0.0), 2: (150.0, 0.0, 0.0), 3: (0.0, 150.0, 0.0)}


def _mission(tmp: Path, extra: str = "") -> Path:
    p = tmp / "m.toml"
    p.write_text(f'extends = "{ROOT / "configs/missions/paper_lawnmower.toml"}"\n'
                 "[channel]\nrange_sigma = 0.0\n"  # exact times: no timing noise
                 "[sitl]\nmodem = \"evologics\"\n[sitl.evologics]\n"
                 "clock_offset = { 1 = 1000.0, 2 = 42.5 }\n"
                 "clock_drift_ppm = { 1 = 20.0, 2 = -10.0 }\nboot_time = 1.0\n" + extra)
    return p


class World:
    """The world's side of the exchange, as ``world_process`` runs it, for nodes 1..3."""

    def __init__(self, mission: Path, emulated: tuple[int, ...]) -> None:
        self.m = load_mission(mission).mission
        self.channel = AcousticChannel(self.m.channel, POSITIONS, seed=1)
        self.link = AcousticLinkServer(self.channel, 0)
        self.emulated = set(emulated)
        self.procs = {}
        self.ports = {}
        for i in emulated:
            self.procs[i] = subprocess.Popen(
                [sys.executable, "-m", "sitl.emulator.lockstep", str(mission), "--sysid", str(i),
                 "--world-port", str(self.link.port), "--tcp-port", "0"],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
        for i, p in self.procs.items():
            line = p.stdout.readline().decode()
            assert line.startswith("ready "), line + p.stderr.read().decode()
            self.ports[i] = int(line.split()[1])
        assert self.link.wait_emulators(self.emulated, 10.0) == set()
        self.seq = 0
        self.t = 0.0

    def frame(self, between=None) -> None:
        """One world frame at ``self.t``: deliveries, TICK, ``between()`` (the daemons'
        part), COLLECT, transmissions onto the channel; then time moves on."""
        t = self.t
        for d in self.channel.poll(t):
            self.link.deliver(d)
        self.seq += 1
        assert self.link.phase(wire.TICK, self.seq, t, t + PERIOD, self.emulated, 5.0) == set()
        if between is not None:
            between()
        self.seq += 1
        assert self.link.phase(wire.COLLECT, self.seq, t, t + PERIOD, self.emulated,
                               5.0) == set()
        for sysid, t_send, frame in self.link.submissions():
            assert self.link.is_emulator(sysid) and t_send >= t - 1e-9
            self.channel.transmit(t_send, sysid, frame, POSITIONS, header=air.HEADER.size)
        self.t = round(t + PERIOD, 9)

    def run_until(self, t_end: float, between=None) -> None:
        while self.t <= t_end + 1e-9:
            self.frame(between)

    def close(self) -> dict[int, str]:
        errs = {}
        for i, p in self.procs.items():
            p.terminate()
            _, err = p.communicate(timeout=5)
            errs[i] = err.decode()
            assert p.returncode == 0, err
        self.link.close()
        return errs


@pytest.fixture
def world(tmp_path):
    worlds = []

    def make(extra: str = "", emulated=(1, 2)) -> World:
        worlds.append(World(_mission(tmp_path, extra), emulated))
        return worlds[-1]

    yield make
    for w in worlds:
        w.close()


def test_ims_through_two_emulator_processes_in_lockstep(world) -> None:
    w = world()
    h1, h2 = Host(w.ports[1]), Host(w.ports[2])
    h1.send(b"AT?AL\n")  # before the first COLLECT: answered as it comes (start-up)
    assert h1.read(1.0) == [at.Value("1")]
    w.frame()
    w.frame()
    h1.send(b"AT?CLOCK\n")  # between frames: waits for the next COLLECT, at t = 0.2
    assert h1.read(0.3) == []
    got = []  # in a frame: answered at its COLLECT, on that frame's time
    w.frame(lambda: got.extend(h1.read(0.3)))
    assert got == []
    (clock,) = h1.read(1.0)
    c1, c2 = ModemClock(1000.0, 20.0), ModemClock(42.5, -10.0)
    assert int(clock.text) == c1.us(0.2)
    t_tx = c1.us(0.5) + 123  # a modem instant between two frames
    got: list = []
    w.frame(lambda: h1.send(at.SendIms(2, b"ping through the emulator", t_tx)))
    w.run_until(1.5, lambda: got.extend(h2.read(0.0)))
    got += h2.read(0.3)
    (rx,) = [x for x in got if isinstance(x, at.RecvIms)]
    assert rx.data == b"ping through the emulator" and rx.src == 1 and rx.dst == 2
    start = c1.world_of_us(t_tx)
    assert at.reception_start_us(rx) == c2.us(start + 150.0 / 1500.0)
    assert h1.read(0.3) == [at.Ok("")]


def test_same_commands_same_transcript(world) -> None:
    """Twice the same exchange gives byte-for-byte the same notifications (nothing in it
    depends on when the processes were scheduled)."""
    transcripts = []
    for _ in range(2):
        w = world()
        h1, h2 = Host(w.ports[1]), Host(w.ports[2])
        w.frame()
        for k in range(3):
            w.frame(lambda k=k, h=h1: h.send(at.SendIm(2, b"im %d" % k, "ack")))
            w.run_until(w.t + 1.0)
        w.frame(lambda h=h1: h.send(b"AT?T\n"))
        w.frame()
        transcripts.append((h1.read(0.5), h2.read(0.5)))
    assert transcripts[0] == transcripts[1]
    out1, out2 = transcripts[0]
    assert out1.count(at.ImReport("DELIVERED", "IM", 2)) == 3
    assert int(out1[-1].text) == pytest.approx(100_000, abs=5)  # AT?T: 150 m one way
    assert [x.data for x in out2 if isinstance(x, at.RecvIm)] == [b"im 0", b"im 1", b"im 2"]


def test_reboot_mid_run_drops_the_connection_and_the_host_reconnects(world) -> None:
    w = world("reboot_at = { 2 = [0.5] }\n")
    h2 = Host(w.ports[2])
    w.run_until(0.4)
    w.frame()  # t = 0.5: the reboot
    with pytest.raises((ConnectionResetError, ConnectionRefusedError, BrokenPipeError)):
        h2.read(1.0)
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.1", w.ports[2]), timeout=1.0)
    w.run_until(1.6)  # boot_time 1 s
    deadline = time.monotonic() + 5
    while True:
        try:
            h2 = Host(w.ports[2])
            break
        except ConnectionRefusedError:
            assert time.monotonic() < deadline
            w.frame()
    w.frame(lambda: h2.send(b"AT?CLOCK\n"))
    w.frame()
    (clock,) = h2.read(1.0)
    t_read = w.t - 2 * PERIOD
    assert int(clock.text) == ModemClock(0.0, -10.0, t_boot=0.5).us(t_read)


def test_a_missing_ack_is_named(world, tmp_path) -> None:
    """An emulator that stops answering: the world's phase returns it as missing."""
    w = world()
    w.frame()
    w.procs[2].send_signal(19)  # SIGSTOP
    try:
        w.seq += 1
        missing = w.link.phase(wire.TICK, w.seq, w.t, w.t + PERIOD, w.emulated, 0.5)
        assert missing == {2}
    finally:
        w.procs[2].send_signal(18)  # SIGCONT
