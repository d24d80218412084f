"""The two leaders on the hardware profile, as real processes, coordinating on GNSS time.

Issue 9, item 4. Each leader is a real ``python -m medusa_onboard.daemon --profile hardware``
process. Its vehicle link and its acoustic modem are real ptys; the surface radio between
the two daemons is real UDP on loopback (each also sends to a socket of the test, which
sees every stamp). The test process plays both low-level controllers (LLCs): it steps
MEDUSA dynamics (``sitl.physics.dynamics.MedusaDynamics``) paced by the wall clock, sends
HEARTBEAT and SYSTEM_TIME at 2 Hz and STW (NAMED_VALUE_FLOAT), GLOBAL_POSITION_INT and
ATTITUDE at 20 Hz over each pty, and applies the SET_ACTUATOR_CONTROL_TARGET it reads back
(zero thrust after 0.5 s without one, as an LLC's own watchdog does). SYSTEM_TIME is the
GNSS time both LLCs share: one UTC, ``UTC0 + wall seconds since the test began``. An LLC
talks only while a daemon is on its port (after the daemon's first frame), so a daemon that
starts later does not read a backlog.

Plan (``MISSION``): a straight 150 m centre path heading north, d = 13 m, v_d = 0.5 m/s;
both leaders start at rest at the start of their offset paths. Coordination gain k = 0.2 m/s
(the shipped missions use 0.1) with u_max = 0.8 m/s so that it never saturates on the
speed limit (0.5 + 0.2 = 0.7): while the along-path gap is over ~1 m (tanh saturated) it
closes at 2 k = 0.4 m/s, then exponentially with time constant 1 / (2 k) = 2.5 s. Real time
cannot be sped up: that is why the gain is twice the shipped one and the path is straight.

Bounds. The in-process model of the same plan (the Leader cores and MedusaDynamics stepped
together on one clock) puts leader 2 9.3 m ahead when leader 3 starts (20 s at 0.5 m/s less
its acceleration), the gap below 1 m 24 s later, then within 0.25 m (the event threshold
c0 = 0.25 m). With the processes (measured): 7.7 m at leader 3's start (leader 2's daemon
takes 2-3 s to start), leader 3's first message 2.8 s after its start, the gap below 1 m
25 s after that, 0.15 m at the end. The test allows 45 s (almost twice: host stalls), then
asks the gap to stay below 1 m for 10 s and within 0.5 m over the last 5 s. On each
daemon's own clock since start (``time_source = "vehicle"``, the behaviour before issue 9,
run beside it at the same time) the same start settles at v_d times the 20 s between the
starts, about 10 m (measured 9.8 m): the test asks for more than 5 m there, so it fails if
coordination reverts to daemon-start clocks. Wall time: about 60 s and 30 s.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
import tomllib
import tty
from collections.abc import Callable
from pathlib import Path

from conftest import VEHICLES, free_udp_port

from medusa_onboard.common.geo import LocalFrame
from medusa_onboard.control.vehicle_model import VehicleModel
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.guidance.paths import Line
from medusa_onboard.guidance.paths import Path as CentrePath
from medusa_onboard.links.vehicle.base import MavParser, pack
from sitl.physics.dynamics import MedusaDynamics

REPO = Path(__file__).resolve().parents[1]
SACT = mavlink.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET
COORD = mavlink.MAVLINK_MSG_ID_MEDUSA_COORDINATION
NVF = mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT

D, V_D, K = 13.0, 0.5, 0.2
LENGTH = 150.0
CENTRE = CentrePath([Line((0.0, 0.0), (LENGTH, 0.0))])
MISSION = f"""# test only: two leaders, a short straight path, fast coordination (see the test)
name = "two_leaders_straight"
[path]
segments = [{{type = "line", start = [0.0, 0.0], end = [{LENGTH}, 0.0]}}]
[formation]
d = {D}
speed = {V_D}
[leaders.core]
u_max = 0.8
coordination = {{k = {K}, c0 = 0.25}}
"""
UTC0_US = 1_800_000_000_000_000  # the shared GNSS time at the test's start (2027-01-15)
LATERAL = {2: -D / 2, 3: D / 2}  # port, starboard
START_GAP = 20.0  # s between the two leaders' starts
FRAME = LocalFrame()  # the vehicle configs' origin


def to_toml(data: dict, prefix: str = "") -> str:
    lines, tables = [], []
    for k, v in data.items():
        (tables if isinstance(v, dict) else lines).append((k, v))
    out = "".join(f"{k} = {json.dumps(v)}\n" for k, v in lines)
    for k, v in tables:
        out += f"\n[{prefix}{k}]\n" + to_toml(v, f"{prefix}{k}.")
    return out


class Pty:
    """A pty pair: the daemon opens ``path``; the test holds both ends (so the daemon's
    exit never hangs the line up) and reads and writes the master, non-blocking."""

    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        os.set_blocking(self.slave, False)
        self.path = os.ttyname(self.slave)

    def read(self) -> bytes:
        try:
            return os.read(self.master, 65536)
        except (BlockingIOError, OSError):
            return b""

    def write(self, data: bytes) -> None:
        with contextlib.suppress(BlockingIOError, OSError):
            os.write(self.master, data)

    def flush_to_daemon(self) -> None:
        """Throw away what we wrote that no daemon read (read it off our slave end)."""
        with contextlib.suppress(BlockingIOError, OSError):
            while os.read(self.slave, 65536):
                pass

    def close(self) -> None:
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)


class FakeLLC:
    """One leader's low-level controller: MEDUSA dynamics at 100 Hz paced by the wall
    clock, sensors out and thruster commands in on a pty (module docstring)."""

    SENSOR_PERIOD = 0.05  # s: ATTITUDE, STW, GLOBAL_POSITION_INT at 20 Hz
    SLOW_PERIOD = 0.5  # s: HEARTBEAT and SYSTEM_TIME at 2 Hz
    WATCHDOG = 0.5  # s without a command: zero thrust

    def __init__(self, sysid: int, t0: float) -> None:
        self.sysid = sysid
        self.pty = Pty()
        self.t0 = t0  # wall time [s, monotonic] of physics time 0
        self.dyn = MedusaDynamics(VehicleModel(), 0.0, LATERAL[sysid], 0.0)  # heading north
        self.mav = mavlink.MAVLink(None, sysid, 1)
        self.parser = MavParser()
        self.cmd = (0.0, 0.0)  # [%]
        self.t_cmd = -math.inf
        self.connected = False  # a daemon is on the port
        self.next_sensor = self.next_slow = 0.0

    def disconnect(self) -> None:
        """Its daemon was killed: be silent until the next one speaks, lose the backlog."""
        self.connected = False
        self.pty.flush_to_daemon()

    def gamma(self) -> float:
        """The vehicle's centre-path parameter [m] from its true position."""
        return CENTRE.project((self.dyn.x, self.dyn.y))[0]

    def pump(self, now: float, utc_us: int) -> None:
        for m in self.parser.feed(self.pty.read()):
            self.connected = True
            if m.get_msgId() == SACT:
                self.cmd = (100.0 * m.controls[0], 100.0 * m.controls[1])
                self.t_cmd = now
        cmd = self.cmd if now - self.t_cmd <= self.WATCHDOG else (0.0, 0.0)
        dyn = self.dyn
        while self.t0 + dyn.t < now:
            dyn.step(*cmd)
        if not self.connected:
            self.next_sensor = self.next_slow = now
            return
        mav = self.mav
        out = []
        if now >= self.next_slow:
            self.next_slow += self.SLOW_PERIOD
            out += [mav.heartbeat_encode(mavlink.MAV_TYPE_SURFACE_BOAT, 0, 0, 0, 4),
                    mav.system_time_encode(utc_us, int(1000 * (now - self.t0)) & 0xFFFFFFFF)]
        if now >= self.next_sensor:
            self.next_sensor += self.SENSOR_PERIOD
            lat, lon = FRAME.to_latlon_e7(dyn.x, dyn.y)
            out += [mav.named_value_float_encode(0, b"STW", dyn.u),
                    mav.global_position_int_encode(0, lat, lon, 0, 0, 0, 0, 0, 0),
                    mav.attitude_encode(0, 0.0, 0.0, dyn.psi, 0.0, 0.0, dyn.r)]
        if out:
            self.pty.write(b"".join(pack(mav, m) for m in out))


class Sink:
    """A UDP socket of the test that the daemons send to (radio peer or GCS)."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.parser = MavParser()

    def messages(self) -> list[mavlink.MAVLink_message]:
        out = []
        while True:
            try:
                data = self.sock.recv(65536)
            except BlockingIOError:
                return out
            out += self.parser.parse_packet(data)

    def close(self) -> None:
        self.sock.close()


class Pair:
    """Leaders 2 and 3 on one clock choice: configs, ptys, LLCs, daemons, what they said."""

    def __init__(self, folder: Path, time_source: str, t0: float) -> None:
        self.folder = folder
        folder.mkdir(parents=True)
        self.t0 = t0
        mission = folder / "mission.toml"
        mission.write_text(MISSION)
        self.radio_sink, self.gcs_sink = Sink(), Sink()
        ports = {2: free_udp_port(), 3: free_udp_port()}
        self.llc = {i: FakeLLC(i, t0) for i in (2, 3)}
        self.modem = {i: Pty() for i in (2, 3)}
        self.config: dict[int, Path] = {}
        for i in (2, 3):
            data = tomllib.loads((VEHICLES / f"leader{i}.toml").read_text())
            data["mission"] = str(mission)
            hw = data["profile"]["hardware"]
            hw["vehicle"].update(port=self.llc[i].pty.path, time_source=time_source)
            hw["modem"]["port"] = self.modem[i].path
            hw["radio"] = {"kind": "udp", "bind_host": "127.0.0.1", "bind_port": ports[i],
                           "peers": [f"127.0.0.1:{ports[5 - i]}",
                                     f"127.0.0.1:{self.radio_sink.port}"]}
            hw["gcs"] = {"host": "127.0.0.1", "port": self.gcs_sink.port,
                         "bind_host": "127.0.0.1", "rates": {"named_values": 5.0}}
            hw["open_timeout"] = 30.0
            self.config[i] = folder / f"leader{i}.toml"
            self.config[i].write_text(to_toml(data))
        self.procs: dict[int, subprocess.Popen] = {}
        self.alive = {2: False, 3: False}  # started and neither killed nor stopped
        self.runs = {2: 0, 3: 0}
        self.stamps: dict[int, list[tuple[float, float, float]]] = {2: [], 3: []}
        self.v_c: dict[int, list[tuple[float, float]]] = {2: [], 3: []}
        self.gaps: list[tuple[float, float]] = []  # (wall [s since t0], gamma_2 - gamma_3)

    def log_dir(self, i: int) -> Path:
        return self.folder / f"logs{i}_{self.runs[i]}"

    def start(self, i: int) -> None:
        self.runs[i] += 1
        log_dir = self.log_dir(i)
        log_dir.mkdir()
        cmd = [sys.executable, "-m", "medusa_onboard.daemon", "--config", str(self.config[i]),
               "--profile", "hardware", "--log-dir", str(log_dir)]
        with (log_dir / "stderr").open("wb") as err:
            self.procs[i] = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL,
                                             stderr=err,
                                             env={**os.environ, "PYTHONPATH": str(REPO)})
        self.alive[i] = True

    def kill(self, i: int) -> None:
        """SIGKILL: no zero thrust, no last words; the LLC's watchdog stops the vehicle."""
        self.alive[i] = False
        self.procs[i].kill()
        self.procs[i].wait(10)
        self.llc[i].disconnect()

    def stop(self) -> dict[int, int]:
        codes = {}
        self.alive = {2: False, 3: False}
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for i, p in self.procs.items():
            try:
                codes[i] = p.wait(15)
            except subprocess.TimeoutExpired:
                p.kill()
                codes[i] = p.wait(5)
        return codes

    def stderr(self, i: int) -> str:
        return (self.log_dir(i) / "stderr").read_text(errors="replace")

    def stop_event(self, i: int) -> dict:
        lines = (self.log_dir(i) / f"leader{i}.log").read_text().splitlines()
        return json.loads(lines[-1])

    def pump(self, now: float) -> None:
        utc = UTC0_US + round((now - self.t0) * 1e6)
        for i in (2, 3):
            if self.alive[i]:
                code = self.procs[i].poll()
                assert code is None, f"leader {i} exited {code}:\n{self.stderr(i)}"
            self.llc[i].pump(now, utc)
            self.modem[i].read()  # nobody pings: drain whatever the modem driver writes
        wall = now - self.t0
        for m in self.radio_sink.messages():
            if m.get_msgId() == COORD:
                self.stamps[m.get_srcSystem()].append((wall, m.time_usec / 1e6, m.gamma))
        for m in self.gcs_sink.messages():
            if m.get_msgId() == NVF and m.name == "v_c":
                self.v_c[m.get_srcSystem()].append((wall, m.value))
        if not self.gaps or wall - self.gaps[-1][0] >= 0.1:
            self.gaps.append((wall, self.llc[2].gamma() - self.llc[3].gamma()))

    def gap(self) -> float:
        return self.gaps[-1][1]

    def trace(self) -> str:
        """The gap every 5 s, for failure messages."""
        step = max(1, round(5.0 / 0.1))
        return ", ".join(f"{w:.0f}s:{g:+.2f}" for w, g in self.gaps[::step])

    def close(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.kill()
                p.wait(5)
        for i in (2, 3):
            self.llc[i].pty.close()
            self.modem[i].close()
        self.radio_sink.close()
        self.gcs_sink.close()


def run(pairs: list[Pair], seconds: float, until: Callable[[], bool] | None = None) -> float:
    """Pump every pair at 100 Hz for ``seconds`` of wall time, or until ``until()`` is
    true; returns the wall time [s since t0] it stopped."""
    end = time.monotonic() + seconds
    tick = time.monotonic()
    while True:
        now = time.monotonic()
        for p in pairs:
            p.pump(now)
        if now >= end or (until is not None and until()):
            return now - pairs[0].t0
        tick += 0.01
        time.sleep(max(0.0, tick - time.monotonic()))


def first_stamp_after(pair: Pair, i: int, wall: float) -> tuple[float, float, float] | None:
    """Leader ``i``'s first message (wall [s], stamp [s], gamma [m]) seen from ``wall`` on."""
    return next((s for s in pair.stamps[i] if s[0] >= wall), None)


def test_leaders_started_20_s_apart_converge_along_the_path_on_gnss_time(
    tmp_path: Path,
) -> None:
    """Leader 3's daemon starts 20 s after leader 2's, both vehicles at the path's start:
    on GNSS time (SYSTEM_TIME) the along-path gap closes below 1 m and stays there; on each
    daemon's own clock (the pair run beside it) it stays about 10 m (module docstring)."""
    t0 = time.monotonic()
    gnss = Pair(tmp_path / "gnss", "system_time", t0)
    own = Pair(tmp_path / "own_clock", "vehicle", t0)  # the behaviour before issue 9
    pairs = [gnss, own]
    try:
        for p in pairs:
            p.start(2)
        run(pairs, START_GAP)
        for p in pairs:
            p.start(3)
        started3 = time.monotonic() - t0
        gap_at_start = {id(p): p.gap() for p in pairs}
        run(pairs, 30.0, lambda: all(first_stamp_after(p, 3, started3) for p in pairs))
        first3 = first_stamp_after(gnss, 3, started3)
        assert first3 is not None, f"leader 3 never broadcast:\n{gnss.stderr(3)}"
        t_first = first3[0]
        converged = run(pairs, 45.0, lambda: abs(gnss.gap()) < 1.0)
        t_conv = converged - t_first
        held_from = len(gnss.gaps)
        end = run(pairs, 10.0)
        held = [g for _, g in gnss.gaps[held_from:]]
        settled = [g for w, g in gnss.gaps if w >= end - 5.0]
        codes = {id(p): p.stop() for p in pairs}
    finally:
        for p in pairs:
            p.close()
    for p in pairs:
        assert codes[id(p)] == {2: 0, 3: 0}, (p.stderr(2), p.stderr(3))
        # the scenario is the issue's: leader 2 was about 10 m ahead when leader 3 started
        assert 5.0 < gap_at_start[id(p)] < 11.0, p.trace()
    # on GNSS time: below 1 m within 45 s of leader 3's first message (measured: 25 s), and
    # it stays there; in the last 5 s within 0.5 m (measured 0.15 m; c0 = 0.25 m)
    assert t_conv < 45.0, f"GNSS time: gap still {gnss.gap():.2f} m: {gnss.trace()}"
    assert max(abs(g) for g in held) < 1.0, gnss.trace()
    assert max(abs(g) for g in settled) < 0.5, gnss.trace()
    # on each daemon's own clock since start the leaders stay about v_d * 20 s apart
    own_gaps = [g for w, g in own.gaps if w >= converged]
    assert min(own_gaps) > 5.0, f"own clocks: {own.trace()}"
    # the stamps: GNSS time on one pair (UTC0 + wall), each daemon's own clock on the other
    for w, stamp, _ in gnss.stamps[2] + gnss.stamps[3]:
        assert abs(stamp - (UTC0_US / 1e6 + w)) < 1.0
    # (each clock's offset from the wall clock: leader 3's started about 20 s later; compared
    # as offsets, not last stamps, which the 10 s refresh leaves up to 10 s apart)
    off2 = max(s - w for w, s, _ in own.stamps[2])
    off3 = max(s - w for w, s, _ in own.stamps[3])
    assert off3 < off2 - 15.0
    for i in (2, 3):
        rep = gnss.stop_event(i)["reports"]
        assert rep["vehicle"]["time_source"] == "system_time"
        assert rep["vehicle"]["time_messages"] > 0 and rep["vehicle"]["common_offset"] > 1e9
        assert rep["leader"]["radio_restarts"] == 0 and rep["leader"]["radio_dropped"] == 0


def test_a_restarted_leader_is_taken_back_at_once(tmp_path: Path) -> None:
    """Leader 3's daemon is SIGKILLed (its LLC stops the vehicle) and started again 8 s later:
    on GNSS time its stamps go on increasing, and leader 2's coordinator uses its very first
    message: leader 2 slows down for it at once (v_c near -k, leader 3 being ~2 m behind),
    instead of predicting it from its last message before the kill for ever (as it did
    with stamps on each daemon's clock since start, which began again near 0: dropped as
    older than the one held). Measured: leader 3 about 2 m behind at its first message,
    leader 2's v_c from within +-0.01 m/s to -0.19 m/s at the next telemetry (5 Hz), the
    gap below 1 m 7 s later."""
    t0 = time.monotonic()
    pair = Pair(tmp_path / "gnss", "system_time", t0)
    try:
        pair.start(2)
        pair.start(3)
        run([pair], 40.0, lambda: bool(pair.stamps[2]) and bool(pair.stamps[3]))
        assert pair.stamps[3], pair.stderr(3)
        run([pair], 10.0)
        gap_before = pair.gap()
        last_before = max(s for _, s, _ in pair.stamps[3])
        killed = time.monotonic() - t0
        pair.kill(3)
        run([pair], 8.0)
        pair.start(3)
        run([pair], 30.0, lambda: first_stamp_after(pair, 3, killed + 0.5) is not None)
        first = first_stamp_after(pair, 3, killed + 0.5)
        assert first is not None, pair.stderr(3)
        t_back, stamp_back, _ = first
        gap_back = pair.gap()
        run([pair], 3.0)
        v_c_after = [v for w, v in pair.v_c[2] if t_back < w <= t_back + 3.0]
        v_c_dead = [v for w, v in pair.v_c[2] if killed + 1.0 < w <= t_back]
        back = run([pair], 30.0, lambda: abs(pair.gap()) < 1.0)
        codes = pair.stop()
    finally:
        pair.close()
    assert codes == {2: 0, 3: 0}, (pair.stderr(2), pair.stderr(3))
    assert abs(gap_before) < 1.0, pair.trace()  # in formation before the kill
    assert gap_back > 1.0, pair.trace()  # leader 3 stopped meanwhile: it is behind
    # leader 2 did not know (it predicted leader 3 from its last message at v_d) ...
    assert min(v_c_dead) > -0.5 * K, pair.trace()
    # ... and slows down for it from its first message after the restart
    assert v_c_after and min(v_c_after) < -0.5 * K, (v_c_after, pair.trace())
    assert stamp_back > last_before + 5.0  # GNSS time: the restarted leader's stamps go on
    assert back - t_back < 30.0 and abs(pair.gap()) < 1.0, pair.trace()
    rep = pair.stop_event(2)["reports"]["leader"]
    assert rep["radio_restarts"] == 0  # no stamp went back: nothing to treat as a restart
