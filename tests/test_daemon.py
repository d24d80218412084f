"""The onboard daemon as a real process against a world played by the test, on loopback.

The test is the world: HIL links (``sitl.multiprocess.hil_world.HilWorldLink``), the
acoustic link server with a real noise-free ``AcousticChannel``, and a socket on the radio
relay's port. The vehicles do not move (no physics), so a range must equal the distance set here.
Every run takes a free port block (``port_base``) and a free GCS port (``udp_port``), so no
test binds or sends to a fixed port. The command line, the config checks and the start-up
time are in ``test_daemon_cli.py``.
"""

from __future__ import annotations

import contextlib
import csv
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

import pytest

from medusa_onboard.common.geo import LocalFrame
from medusa_onboard.daemon import cli
from medusa_onboard.daemon.logs import read_tlog
from medusa_onboard.daemon.role_core import ESTIMATE_COLUMNS, RANGE_COLUMNS
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.dialect.install import install
from medusa_onboard.links.sim_ports import sim_ports
from medusa_onboard.links.vehicle.base import MavParser, pack
from medusa_onboard.roles.params import PARAMS
from sitl.multiprocess.acoustic_link import AcousticLinkServer
from sitl.multiprocess.hil_world import HilWorldLink
from sitl.physics.channel import AcousticChannel, ChannelConfig

SACT = mavlink.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET
REPO = Path(__file__).resolve().parents[1]
VEHICLES = REPO / "configs" / "vehicles"
MISSION = REPO / "configs" / "missions" / "paper_lawnmower.toml"
DT = 0.1
START_TIMEOUT = 60.0  # s: wall time for a daemon to import and open its links
# poses (x north, y east [m], heading [rad] at t = 0); leader 3 has no daemon in these tests
POSES = {1: (0.0, 0.0, 0.3), 2: (30.0, 0.0, 1.0), 3: (0.0, 40.0, -0.5)}
TURN = {2: 0.05}  # leader 2's compass turns this much per frame [rad] (nothing else moves)


# ---------------------------------------------------------------------- helpers
def write_config(tmp: Path, src: str, **changes: object) -> Path:
    """A copy of a shipped vehicle config with the mission made absolute and top-level or
    ``profile.sim.*`` values changed (``gcs={...}`` replaces profile.sim.gcs)."""
    data = tomllib.loads((VEHICLES / f"{src}.toml").read_text())
    data["mission"] = str(MISSION)
    for k, v in changes.items():
        if k in ("gcs", "modem", "vehicle", "radio"):
            data["profile"]["sim"][k] = v
        else:
            data[k] = v
    path = tmp / f"{src}.toml"
    path.write_text(to_toml(data))
    return path


def to_toml(data: dict, prefix: str = "") -> str:
    lines, tables = [], []
    for k, v in data.items():
        if isinstance(v, dict):
            tables.append((k, v))
        else:
            lines.append(f"{k} = {json.dumps(v)}")
    out = "\n".join(lines) + "\n"
    for k, v in tables:
        name = f"{prefix}{k}"
        out += f"\n[{name}]\n" + to_toml(v, name + ".")
    return out


class DaemonProcess:
    """A medusa-onboard subprocess (stdout/stderr to files), run with ``--port-base base``
    and the extra arguments (e.g. ``--gcs-port N``)."""

    def __init__(self, config: Path, base: int, log_dir: Path, *extra: str) -> None:
        self.log_dir = log_dir
        log_dir.mkdir(parents=True, exist_ok=True)
        self.name = config.stem
        self.err_path = log_dir / f"{self.name}.stderr"
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        cmd = [sys.executable, "-m", "medusa_onboard.daemon", "--config", str(config),
               "--port-base", str(base), "--log-dir", str(log_dir), *extra]
        with self.err_path.open("wb") as err:
            self.proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                                         stderr=err)

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        return self.wait(timeout)

    def wait(self, timeout: float) -> int:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
            raise AssertionError(
                f"{self.name} did not exit in {timeout} s:\n{self.stderr()}") from None

    def stderr(self) -> str:
        return self.err_path.read_text(errors="replace")

    def events(self) -> list[dict]:
        lines = (self.log_dir / f"{self.name}.log").read_text().splitlines()
        return [json.loads(line) for line in lines]

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)


class World:
    """Lockstep world for the vehicles ``sysids`` of a run with base port ``base``."""

    def __init__(self, base: int, sysids: tuple[int, ...]) -> None:
        self.base = base
        self.channel = AcousticChannel(ChannelConfig(), tuple(POSES), seed=0)
        self.server = AcousticLinkServer(self.channel, sim_ports(base, 1).acoustic_world)
        self.links = {s: HilWorldLink.for_vehicle(s, base) for s in sysids}
        self.relay = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.relay.bind(("127.0.0.1", sim_ports(base, 1).radio_relay))
        self.relay.setblocking(False)
        self.k = 0
        self.answers: dict[int, list[tuple[int, int]]] = {s: [] for s in sysids}  # (stamp, usec)

    @property
    def t(self) -> float:
        return self.k * DT

    def positions(self) -> dict[int, tuple[float, float]]:
        return {i: (x, y) for i, (x, y, _) in POSES.items()}

    def _sense(self, stamp_t: float) -> dict[int, int]:
        stamps = {}
        for s, link in self.links.items():
            x, y, psi = POSES[s]
            psi += TURN.get(s, 0.0) * self.k
            stamps[s] = link.send_sensors(stamp_t, psi, 0.0, 0.0, x, y)
        return stamps

    def connect(self, daemons: list[DaemonProcess]) -> None:
        """Frame 0: repeat the first sensor frame until every daemon answers it."""
        pending = set(self.links)
        deadline = time.monotonic() + START_TIMEOUT
        while pending:
            for d in daemons:
                assert d.proc.poll() is None, f"{d.name} exited early:\n{d.stderr()}"
            assert time.monotonic() < deadline, "daemons did not answer the first frame"
            for s in list(pending):
                x, y, psi = POSES[s]
                stamp = self.links[s].send_sensors(0.0, psi, 0.0, 0.0, x, y)
                a = self.links[s].wait_actuators(stamp, 0.2)
                if a is not None:
                    assert a.time_usec == stamp
                    self.answers[s].append((stamp, a.time_usec))
                    pending.discard(s)
        self._submissions()

    def _submissions(self) -> None:
        for sysid, t_send, frame in self.server.submissions():
            self.channel.transmit(t_send, sysid, frame, self.positions())

    def step(self, before_sensors=None) -> None:
        """One lockstep frame: deliveries due, sensors, wait for every answer, then put
        the transmissions handed over in this frame on the channel."""
        self.k += 1
        for d in self.channel.poll(self.t):
            self.server.deliver(d)
        if before_sensors is not None:
            before_sensors(self)
        stamps = self._sense(self.t)
        for s, link in self.links.items():
            a = link.wait_actuators(stamps[s], 10.0)
            assert a is not None, f"vehicle {s} did not answer the frame at t={self.t:.1f}"
            self.answers[s].append((stamps[s], a.time_usec))
        self._submissions()

    def relay_frames(self) -> list[mavlink.MAVLink_message]:
        parser, out = MavParser(), []
        while True:
            try:
                data = self.relay.recv(65535)
            except BlockingIOError:
                return out
            out += parser.parse_packet(data)

    def drain_actuators(self, seconds: float = 0.3) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            for link in self.links.values():
                link.poll_actuators()
            time.sleep(0.01)

    def close(self) -> None:
        for link in self.links.values():
            link.close()
        self.server.close()
        self.relay.close()


def mavlogdump(tlog: Path) -> str:
    import pymavlink

    install()
    tool = Path(pymavlink.__file__).parent / "tools" / "mavlogdump.py"
    res = subprocess.run([sys.executable, str(tool), "--dialect", "medusa", str(tlog)],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    return res.stdout


def coordination_frame(sysid: int, t: float, gamma: float) -> bytes:
    mav = mavlink.MAVLink(None, sysid, 1)
    return pack(mav, mav.medusa_coordination_encode(round(t * 1e6), gamma))


def assert_zero_thrust_last(world: World) -> None:
    for s, link in world.links.items():
        assert link.latest is not None
        assert (link.latest.port, link.latest.stbd) == (0.0, 0.0), f"vehicle {s}"
        assert not link.latest_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


# ---------------------------------------------------------------------- end to end
def gcs_socket(port: int) -> socket.socket:
    """A ground station listening on 127.0.0.1:port (50 ms receive timeout)."""
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", port))
    gcs.settimeout(0.05)
    return gcs


def gcs_received(gcs: socket.socket) -> list[mavlink.MAVLink_message]:
    """Every MAVLink message waiting on ``gcs`` (until 50 ms of silence)."""
    got: list[mavlink.MAVLink_message] = []
    parser = MavParser()
    with contextlib.suppress(TimeoutError):
        while True:
            got += parser.parse_packet(gcs.recv(65535))
    return got


# ---------------------------------------------------------------------- end to end
def test_follower_ranges_a_leader_through_the_acoustic_channel_then_stops_on_sigterm(
    tmp_path: Path, port_base: int, udp_port: Callable[..., int],
) -> None:
    base = port_base
    logs = tmp_path / "logs"
    gcs_port = udp_port()
    gcs = gcs_socket(gcs_port)  # --gcs-port: both daemons' telemetry comes here
    world = World(base, (1, 2))
    daemons = [DaemonProcess(VEHICLES / "leader2.toml", base, logs, "--gcs-port", str(gcs_port)),
               DaemonProcess(VEHICLES / "follower.toml", base, logs, "--gcs-port", str(gcs_port))]
    try:
        world.connect(daemons)

        def coordination_from_3(w: World) -> None:  # as the relay would forward it
            if w.k == 5:
                w.relay.sendto(coordination_frame(3, 0.3, 7.5),
                               ("127.0.0.1", sim_ports(base, 2).radio))

        while world.t < 1.5 - 1e-9:
            world.step(coordination_from_3)
        relayed = world.relay_frames()
        codes = [d.stop() for d in daemons]
        world.drain_actuators()
        telemetry = gcs_received(gcs)
    finally:
        for d in daemons:
            d.kill()
        world.close()
        gcs.close()
    leader, follower = daemons
    assert codes == [0, 0], leader.stderr() + follower.stderr()
    heartbeats = {m.get_srcSystem() for m in telemetry if m.get_type() == "HEARTBEAT"}
    assert heartbeats == {1, 2}  # both at the --gcs-port given, none elsewhere
    for d in daemons:
        config_event = next(e for e in d.events() if e["event"] == "config")
        assert config_event["settings"]["gcs"]["targets"] == [["127.0.0.1", gcs_port]]

    # every lockstep frame answered with its own stamp
    for s in (1, 2):
        assert len(world.answers[s]) == 16
        assert all(stamp == usec for stamp, usec in world.answers[s])
    assert_zero_thrust_last(world)

    # the follower's range to leader 2 is the distance set, with the leader's heading
    with (logs / "ranges.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == RANGE_COLUMNS
    (row,) = [r for r in rows if int(r["leader"]) == 2]
    assert float(row["range"]) == pytest.approx(30.0, abs=1e-6)
    assert float(row["t_mid"]) == pytest.approx(0.22, abs=1e-9)  # (0 + 0.44) / 2
    assert float(row["t"]) == pytest.approx(0.8, abs=1e-9)  # delivered at 0.73: frame 0.8
    assert row["accepted"] == "1"
    # the reply starts at 0.42 s: it is built in frame 0.4 after that frame's sensors (as in
    # sitl.simulate), so it carries the heading of frame 4, not of frame 3 (1.15 rad)
    assert float(row["heading"]) == pytest.approx(1.0 + 4 * TURN[2],
                                                  abs=math.radians(360 / 512) + 1e-6)
    with (logs / "estimates.csv").open() as f:
        est = list(csv.reader(f))
    assert est[0] == ESTIMATE_COLUMNS
    assert [float(r[0]) for r in est[1:]] == pytest.approx([k * DT for k in range(16)])

    # the surface radio: leader 2's coordination reached the relay, 3's reached leader 2
    coord = [m for m in relayed if m.get_type() == "MEDUSA_COORDINATION"]
    assert coord and all(m.get_srcSystem() == 2 for m in coord)
    assert all(m.time_usec % 100_000 == 0 for m in coord)

    # logs: JSON lines from start to stop, counters in the stop event
    for d in daemons:
        ev = d.events()
        assert ev[0]["event"] == "start" and ev[-1]["event"] == "stop"
        assert ev[-1]["exit_code"] == 0 and "SIGTERM" in ev[-1]["reason"]
    rep = leader.events()[-1]["reports"]
    assert rep["radio"]["received"] == 1 and rep["daemon"]["radio_in"] == 1
    assert rep["leader"]["pings_answered"] == 1
    assert follower.events()[-1]["reports"]["ranging"]["ok"] == 1

    # tlogs: the acoustic frames both ways, readable by mavlogdump.py
    types = {}
    for name in ("follower", "leader2"):
        msgs = [MavParser().parse_packet(f)[0] for _, f in read_tlog(logs / f"{name}.tlog")]
        types[name] = [m.get_type() for m in msgs if m.get_type().startswith("MEDUSA")]
    assert types["follower"] == ["MEDUSA_RANGE_PING", "MEDUSA_RANGE_REPLY"]
    assert {"MEDUSA_RANGE_PING", "MEDUSA_RANGE_REPLY", "MEDUSA_COORDINATION"} <= set(
        types["leader2"])
    dump = mavlogdump(logs / "leader2.tlog")
    assert "MEDUSA_RANGE_REPLY" in dump and "MEDUSA_COORDINATION" in dump


@pytest.mark.parametrize(("src", "sysid"), [("follower", 1), ("leader3", 3)])
def test_gcs_traffic_does_not_disturb_the_daemon_and_gets_telemetry(
    tmp_path: Path, port_base: int, src: str, sysid: int
) -> None:
    base = port_base
    ports = sim_ports(base, sysid)
    cfg = write_config(tmp_path, src, gcs={"follow_port_base": True})
    gcs = gcs_socket(ports.gcs_monitor)
    mav = mavlink.MAVLink(None, 255, 190)
    to = ("127.0.0.1", ports.gcs_local)
    world = World(base, (sysid,))
    d = DaemonProcess(cfg, base, tmp_path / "logs")
    try:
        world.connect([d])
        junk = [
            b"\x00garbage\xfd\x09\x00",
            pack(mav, mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                           0, 0, mavlink.MAV_STATE_ACTIVE)),
            pack(mav, mav.command_long_encode(sysid, 1, 520, 0, 1, 0, 0, 0, 0, 0, 0)),
            pack(mav, mav.param_request_list_encode(sysid, 1)),
            pack(mav, mav.file_transfer_protocol_encode(0, sysid, 1, [0] * 251)),
            pack(mav, mav.command_long_encode(sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))[:-3],
        ]
        for frame in junk:
            gcs.sendto(frame, to)
        while world.t < 3.0 - 1e-9:
            world.step()
            for frame in junk:
                gcs.sendto(frame, to)
        assert d.stop() == 0, d.stderr()
        world.drain_actuators()
        got = gcs_received(gcs)
    finally:
        d.kill()
        world.close()
        gcs.close()
    assert all(stamp == usec for stamp, usec in world.answers[sysid])
    assert_zero_thrust_last(world)
    ours = [m for m in got if (m.get_srcSystem(), m.get_srcComponent()) == (sysid, 1)]
    by_type: dict[str, list] = {}
    for m in ours:
        by_type.setdefault(m.get_type(), []).append(m)
    hb = by_type["HEARTBEAT"]
    want = mavlink.MAV_TYPE_SUBMARINE if sysid == 1 else mavlink.MAV_TYPE_SURFACE_BOAT
    assert {m.type for m in hb} == {want}
    assert {m.autopilot for m in hb} == {mavlink.MAV_AUTOPILOT_GENERIC}
    assert hb[-1].system_status == mavlink.MAV_STATE_POWEROFF
    acks = by_type["COMMAND_ACK"]  # REQUEST_AUTOPILOT_CAPABILITIES: answered
    assert {(a.command, a.result, a.target_system) for a in acks} == {
        (520, mavlink.MAV_RESULT_ACCEPTED, 255)}
    assert by_type["AUTOPILOT_VERSION"][0].uid == sysid
    naks = by_type["FILE_TRANSFER_PROTOCOL"]  # MAVFTP: a NAK at once
    assert naks and all(n.payload[3] == 129 and n.target_system == 255 for n in naks)
    params = by_type["PARAM_VALUE"]
    n_params = len([p for p in PARAMS if ("follower" if sysid == 1 else "leader") in p.roles])
    assert {p.param_count for p in params} == {n_params}
    assert {p.param_id for p in params} >= {"SYSID_THISMAV", "FORM_D", "FORM_SPEED"}
    att = by_type["ATTITUDE"]
    assert att[-1].yaw == pytest.approx(POSES[sysid][2], abs=1e-5)
    # 2 Hz of vehicle time over frames 0..3.0 s: 7 bursts
    assert [a.time_boot_ms for a in att] == [0, 500, 1000, 1500, 2000, 2500, 3000]
    names = {m.name for m in by_type["NAMED_VALUE_FLOAT"]}
    assert all(len(n) <= 10 for n in names)
    if sysid == 1:
        assert {"xi", "v_ref", "rng_ok", "ac_tx"} <= names
        assert "GLOBAL_POSITION_INT" not in by_type  # the AUV has no position
        # a surface mission: no depth, so no SCALED_PRESSURE and altitude 0 as before
        assert "SCALED_PRESSURE" not in by_type
        assert {m.alt for m in by_type["VFR_HUD"]} == {0.0}
    else:
        assert {"gamma", "pings_ans", "radio_tx"} <= names
        pos = by_type["GLOBAL_POSITION_INT"][-1]
        x, y = LocalFrame().from_latlon_e7(pos.lat, pos.lon)
        assert (x, y) == pytest.approx(POSES[sysid][:2], abs=0.02)
        assert pos.lat != 0 and pos.lon != 0
    rep = d.events()[-1]["reports"]["gcs"]
    assert rep["requests_answered"] >= 2 and rep["gcs_heartbeats"] >= 2
    assert rep["malformed"] >= 2 and rep["ftp_naks"] >= 2


def test_world_going_silent_zeroes_thrust_and_exits_4(
    tmp_path: Path, port_base: int, udp_port: Callable[..., int]
) -> None:
    base = port_base
    cfg = write_config(tmp_path, "leader2", link_timeout=1.0)
    world = World(base, (2,))
    d = DaemonProcess(cfg, base, tmp_path / "logs", "--gcs-port", str(udp_port()))
    try:
        world.connect([d])
        for _ in range(5):
            world.step()
        t0 = time.monotonic()
        code = d.wait(10.0)
        waited = time.monotonic() - t0
        world.drain_actuators()
    finally:
        d.kill()
        world.close()
    assert code == 4, d.stderr()
    assert 0.9 < waited < 8.0
    assert_zero_thrust_last(world)
    stop = d.events()[-1]
    assert stop["event"] == "stop" and stop["exit_code"] == 4
    assert "world silent" in stop["reason"]
    assert any(e["event"] == "link" and e["state"] == "down" for e in d.events())


def test_bad_config_exits_2_naming_the_file_and_the_key(tmp_path: Path, port_base: int) -> None:
    cfg = write_config(tmp_path, "follower", link_timeout=-1.0)
    d = DaemonProcess(cfg, port_base, tmp_path / "logs")
    code = d.wait(30.0)
    assert code == 2
    err = d.stderr()
    assert str(cfg) in err and "link_timeout" in err and "greater than 0" in err


def test_hardware_profile_ticks_at_most_at_control_rate_and_stops_cleanly(
    tmp_path: Path,
) -> None:
    """Serial LLC and modem on ptys: the test plays the LLC (HEARTBEAT, speed through water,
    ATTITUDE at 50 Hz); the daemon ticks at <= 10 Hz and zeroes the thrusters on SIGTERM."""
    ptys = {}
    for name in ("llc", "modem"):
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        ptys[name] = (master, slave, os.ttyname(slave))
    data = tomllib.loads((VEHICLES / "follower.toml").read_text())
    data["mission"] = str(MISSION)
    hw = data["profile"]["hardware"]
    hw["vehicle"]["port"] = ptys["llc"][2]
    hw["modem"]["port"] = ptys["modem"][2]
    hw["gcs"] = {"enabled": False}
    hw["open_timeout"] = 10.0
    cfg = tmp_path / "follower.toml"
    cfg.write_text(to_toml(data))
    llc = mavlink.MAVLink(None, 1, 1)
    commands: list[mavlink.MAVLink_message] = []
    modem_bytes = b""
    parser = MavParser()
    logs = tmp_path / "logs"
    cmd = [sys.executable, "-m", "medusa_onboard.daemon", "--config", str(cfg), "--profile",
           "hardware", "--log-dir", str(logs)]
    err_path = tmp_path / "stderr"
    with err_path.open("wb") as err:
        proc = subprocess.Popen(cmd, cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)},
                                stdout=subprocess.DEVNULL, stderr=err)

    def pump(seconds: float) -> None:
        nonlocal modem_bytes
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            out = b"".join(pack(llc, m) for m in (
                llc.heartbeat_encode(mavlink.MAV_TYPE_SUBMARINE, 0, 0, 0, 4),
                llc.named_value_float_encode(0, b"STW", 0.3),
                llc.attitude_encode(0, 0.0, 0.0, 0.7, 0.0, 0.0, 0.01)))
            with contextlib.suppress(OSError):
                os.write(ptys["llc"][0], out)
            for name in ("llc", "modem"):
                try:
                    got = os.read(ptys[name][0], 65536)
                except (BlockingIOError, OSError):
                    continue
                if name == "llc":
                    commands.extend(m for m in parser.feed(got) if m.get_msgId() == SACT)
                else:
                    modem_bytes += got
            time.sleep(0.02)

    try:
        deadline = time.monotonic() + START_TIMEOUT
        while not commands and time.monotonic() < deadline:
            assert proc.poll() is None, err_path.read_text()
            pump(0.1)
        pump(2.5)
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(15.0)
        pump(0.2)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        for master, slave, _ in ptys.values():
            os.close(master)
            os.close(slave)
    assert code == 0, err_path.read_text()
    with (logs / "estimates.csv").open() as f:
        ticks = [float(r["t"]) for r in csv.DictReader(f)]  # one row per control tick
    assert len(ticks) >= 5
    assert min(b - a for a, b in zip(ticks, ticks[1:], strict=False)) >= 0.09 - 1e-9
    assert len(commands) >= len(ticks)  # every tick commanded the thrusters
    last = commands[-1]
    assert (last.controls[0], last.controls[1]) == (0.0, 0.0)
    assert (last.target_system, last.group_mlx) == (1, 0)
    # the follower pinged leader 2 through the serial modem at its first tick
    pings = [m for m in MavParser().parse_packet(modem_bytes)
             if m.get_type() == "MEDUSA_RANGE_PING"]
    assert pings and pings[0].target_system == 2
    stop = [json.loads(x) for x in (logs / "follower.log").read_text().splitlines()][-1]
    assert stop["event"] == "stop" and stop["exit_code"] == 0
    assert stop["reports"]["daemon"]["frames"] == len(ticks)
    assert stop["reports"]["daemon"]["skipped"] > 0  # 50 Hz attitude, <= 10 Hz ticks


# ---------------------------------------------------------------------- links at start
def test_a_link_that_cannot_open_exits_3(
    tmp_path: Path, capsys: pytest.CaptureFixture, port_base: int, udp_port: Callable[..., int]
) -> None:
    base = port_base
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", sim_ports(base, 2).radio))  # leader 2's radio port is taken
    try:
        code = cli.main(["--config", str(VEHICLES / "leader2.toml"), "--port-base", str(base),
                         "--gcs-port", str(udp_port()), "--log-dir", str(tmp_path)])
    finally:
        busy.close()
    assert code == cli.EXIT_LINK_START
    assert "surface radio" in capsys.readouterr().err
    events = [json.loads(s) for s in (tmp_path / "leader2.log").read_text().splitlines()]
    assert events[-1]["event"] == "stop" and events[-1]["exit_code"] == 3


@pytest.mark.parametrize("missing", ["vehicle", "modem"])
def test_a_missing_serial_port_exits_3_after_the_open_timeout(
    tmp_path: Path, capsys: pytest.CaptureFixture, missing: str
) -> None:
    master, slave = os.openpty()
    try:
        data = tomllib.loads((VEHICLES / "follower.toml").read_text())
        data["mission"] = str(MISSION)
        hw = data["profile"]["hardware"]
        hw["vehicle"]["port"] = hw["modem"]["port"] = os.ttyname(slave)
        hw[missing]["port"] = str(tmp_path / "ttyNONE")
        hw["gcs"] = {"enabled": False}
        hw["open_timeout"] = 0.3
        cfg = tmp_path / "follower.toml"
        cfg.write_text(to_toml(data))
        code = cli.main(["--config", str(cfg), "--profile", "hardware",
                         "--log-dir", str(tmp_path / "logs")])
    finally:
        os.close(master)
        os.close(slave)
    assert code == cli.EXIT_LINK_START
    err = capsys.readouterr().err
    assert "ttyNONE" in err and ("vehicle link" if missing == "vehicle" else "modem") in err
