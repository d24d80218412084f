"""Commands and parameters through a real daemon process (leader 2, the sim profile),
against the world played by ``test_daemon.World`` on loopback: the ground station is a
real UDP socket signing with pymavlink and the vehicle key from ``[security]``.

Every command path end to end: unsigned, wrong key, signed (in force at the next control
frame: the thrust of the world's next frame), replayed, a forged far-future frame followed
by a good command, replayed after a restart of the daemon (its signing state in the log
folder); a parameter round trip; the ``command`` and ``param`` events of the JSON log.
"""

from __future__ import annotations

import contextlib
import socket
import time
from pathlib import Path

import pytest
import test_daemon
from conftest import signing_now
from test_daemon import DaemonProcess, World, gcs_socket, write_config

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.signing import generate_key, setup_signing, write_key_file
from medusa_onboard.links.sim_ports import sim_ports
from medusa_onboard.links.vehicle.base import MavParser, pack
from medusa_onboard.monitor.fleet import FleetModel

SYSID = 2
WAIT = 3.0  # s of wall time for an answer (the daemon answers within a few ms)
ON_ITS_PATH = (113.5, 115.0, -1.5708)  # leader 2 5 m along its path of paper_lawnmower


@pytest.fixture(autouse=True)
def leader_on_its_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """The world's leader 2 where its path starts (test_daemon's pose is past its end),
    not turning, so it follows its path with thrust."""
    monkeypatch.setitem(test_daemon.POSES, SYSID, ON_ITS_PATH)
    monkeypatch.setattr(test_daemon, "TURN", {})


class Station:
    """The ground station: one socket on the GCS port of the run (B + 4), sending to the
    daemon's GCS end (B + 10 sysid + 4)."""

    def __init__(self, sock: socket.socket, to: tuple[str, int]) -> None:
        self.sock = sock
        self.to = to
        self.parser = MavParser()
        self.seen: list = []  # everything received
        self._used: set[int] = set()  # ids of the messages wait_for returned

    def mav(self, key: bytes | None, ts: int | None = None) -> mavlink.MAVLink:
        mav = mavlink.MAVLink(None, 255, 190)
        if key is not None:
            setup_signing(mav, key, 0)
            if ts is not None:
                mav.signing.timestamp = ts
        return mav

    def send(self, frame: bytes) -> bytes:
        self.sock.sendto(frame, self.to)
        return frame

    def wait_for(self, kind: str, pred=lambda m: True, timeout: float = WAIT, after: int = 0):
        """The first message of ``kind`` matching ``pred`` not returned yet, received after
        the ``after`` first ones (already, or within ``timeout``)."""
        end = time.monotonic() + timeout
        while True:
            for m in self.seen[after:]:
                if (m.get_type() == kind and m.get_srcSystem() == SYSID and pred(m)
                        and id(m) not in self._used):
                    self._used.add(id(m))
                    return m
            if time.monotonic() >= end:
                raise AssertionError(f"no {kind} from the daemon within {timeout} s")
            with contextlib.suppress(TimeoutError):
                self.seen += self.parser.parse_packet(self.sock.recv(65535))

    def model(self) -> FleetModel:
        """The monitor's model of everything seen, each message received at 1000 s + the
        daemon's time of sending (no delay)."""
        model = FleetModel()
        for m in self.seen:
            model.update(m, 1000.0 + getattr(m, "time_boot_ms", 0) / 1000.0)
        return model

    def command(self, mav: mavlink.MAVLink, command: int, p1: float = 0.0,
                frame: bytes | None = None) -> tuple[int, bytes]:
        """Send (or resend ``frame``) a COMMAND_LONG; its COMMAND_ACK's result."""
        frame = frame or pack(mav, mav.command_long_encode(SYSID, 1, command, 0, p1, 0, 0, 0,
                                                           0, 0, 0))
        self.send(frame)
        ack = self.wait_for("COMMAND_ACK", lambda m: m.command == command)
        return ack.result, frame


def thrust(world: World) -> tuple[float, float]:
    a = world.links[SYSID].latest
    return a.port, a.stbd


def start(tmp: Path, base: int, key: Path, logs: Path) -> tuple[World, DaemonProcess]:
    cfg = write_config(tmp, "leader2", gcs={"follow_port_base": True},
                       security={"command_key": str(key)})
    world = World(base, (SYSID,))
    d = DaemonProcess(cfg, base, logs)
    world.connect([d])
    return world, d


def station(tmp_path: Path, port_base: int):
    """A fresh vehicle key file, the run's ports and log folder, and the ground station on
    the run's GCS port: (key file, key, ports, logs, its socket, the Station)."""
    key_file = tmp_path / "vehicle-2.key"
    key = write_key_file(key_file)
    ports = sim_ports(port_base, SYSID)
    sock = gcs_socket(ports.gcs_monitor)
    return (key_file, key, ports, tmp_path / "logs", sock,
            Station(sock, ("127.0.0.1", ports.gcs_local)))


def test_every_command_path_and_a_parameter_round_trip_through_the_daemon(
        tmp_path: Path, port_base: int) -> None:
    key_file, key, ports, logs, sock, gcs = station(tmp_path, port_base)
    disarm = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    world, d = start(tmp_path, port_base, key_file, logs)
    try:
        for _ in range(10):
            world.step()
        assert thrust(world) != (0.0, 0.0)  # following its path

        # unsigned, wrong key: denied, the thrust goes on
        assert gcs.command(gcs.mav(None), disarm, 0.0)[0] == mavlink.MAV_RESULT_DENIED
        assert gcs.command(gcs.mav(generate_key()), disarm, 0.0)[0] == \
            mavlink.MAV_RESULT_DENIED
        world.step()
        assert thrust(world) != (0.0, 0.0)

        # signed: accepted, zero thrust from the next frame
        good = gcs.mav(key)
        armed = gcs.wait_for("HEARTBEAT", after=len(gcs.seen))
        assert armed.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        result, disarm_frame = gcs.command(good, disarm, 0.0)
        assert result == mavlink.MAV_RESULT_ACCEPTED
        mark = len(gcs.seen)
        world.step()
        assert thrust(world) == (0.0, 0.0)
        hb = gcs.wait_for("HEARTBEAT", after=mark)
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED

        # replayed: denied
        assert gcs.command(good, disarm, frame=disarm_frame)[0] == mavlink.MAV_RESULT_DENIED

        # a forged frame far in the future, then a good one: the good one is accepted
        forged = gcs.mav(generate_key(), ts=signing_now(10**7))
        assert gcs.command(forged, disarm, 1.0)[0] == mavlink.MAV_RESULT_DENIED
        assert gcs.command(good, disarm, 1.0)[0] == mavlink.MAV_RESULT_ACCEPTED
        world.step()
        assert thrust(world) != (0.0, 0.0)

        # hold: paused on the path, in the HEARTBEAT and a STATUSTEXT
        assert gcs.command(good, mavlink.MAV_CMD_DO_PAUSE_CONTINUE, 0.0)[0] == \
            mavlink.MAV_RESULT_ACCEPTED
        gcs.wait_for("STATUSTEXT", lambda m: "hold commanded" in m.text)
        hb = gcs.wait_for("HEARTBEAT", after=len(gcs.seen))
        assert hb.custom_mode == mavlink.MEDUSA_LEADER_MODE_PAUSED

        # a parameter: set (signed), read back, refused out of bounds
        gcs.send(pack(good, good.param_set_encode(SYSID, 1, b"CO_K", 0.2,
                                                  mavlink.MAV_PARAM_TYPE_REAL32)))
        pv = gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == "CO_K")
        assert abs(pv.param_value - 0.2) < 1e-6
        gcs.send(pack(good, good.param_request_read_encode(SYSID, 1, b"CO_K", -1)))
        pv = gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == "CO_K")
        assert abs(pv.param_value - 0.2) < 1e-6
        gcs.send(pack(good, good.param_set_encode(SYSID, 1, b"CO_K", -1.0,
                                                  mavlink.MAV_PARAM_TYPE_REAL32)))
        pv = gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == "CO_K")
        assert abs(pv.param_value - 0.2) < 1e-6
        world.step()
        assert d.stop() == 0, d.stderr()
        events = d.events()
    finally:
        d.kill()
        world.close()

    commands = [e for e in events if e.get("event") == "command"]
    assert [(e.get("command"), e["accepted"]) for e in commands if "command" in e] == [
        ("disarm", True), ("arm", True), ("hold", True)]
    # the refusals by the link (unsigned, bad key, replay): logged at most once a second
    assert 1 <= sum(not e["accepted"] for e in commands if "command" not in e) <= 4
    params = [(e["id"], e["accepted"]) for e in events if e.get("event") == "param"]
    assert params == [("CO_K", True), ("CO_K", False)]
    rep = events[-1]["reports"]["gcs"]
    assert (rep["unsigned"], rep["bad_signature"], rep["replay"]) == (1, 2, 1)

    # the daemon again on the same log folder: the accepted frame replayed is denied
    world, d = start(tmp_path, port_base, key_file, logs)
    try:
        assert gcs.command(good, disarm, frame=disarm_frame)[0] == mavlink.MAV_RESULT_DENIED
        assert gcs.command(good, disarm, 0.0)[0] == mavlink.MAV_RESULT_ACCEPTED
        world.step()
        assert thrust(world) == (0.0, 0.0)
        assert d.stop() == 0, d.stderr()
        assert d.events()[-1]["reports"]["gcs"]["replay"] == 1
    finally:
        d.kill()
        world.close()
        sock.close()


def test_a_daemon_without_a_command_key_refuses_every_command(tmp_path: Path,
                                                              port_base: int) -> None:
    ports = sim_ports(port_base, SYSID)
    cfg = write_config(tmp_path, "leader2", gcs={"follow_port_base": True})
    sock = gcs_socket(ports.gcs_monitor)
    gcs = Station(sock, ("127.0.0.1", ports.gcs_local))
    world = World(port_base, (SYSID,))
    d = DaemonProcess(cfg, port_base, tmp_path / "logs")
    try:
        world.connect([d])
        world.step()
        res, _ = gcs.command(gcs.mav(generate_key()), mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)
        assert res == mavlink.MAV_RESULT_DENIED
        world.step()
        assert thrust(world) != (0.0, 0.0)
        assert d.stop() == 0
        events = d.events()
    finally:
        d.kill()
        world.close()
        sock.close()
    assert any(e.get("event") == "security" for e in events)
    assert events[-1]["reports"]["gcs"]["no_key"] == 1


def test_a_bad_key_file_is_a_configuration_error_naming_the_key(tmp_path: Path,
                                                                port_base: int) -> None:
    bad = tmp_path / "vehicle-2.key"
    bad.write_text("not hex\n")
    cfg = write_config(tmp_path, "leader2", security={"command_key": str(bad)})
    d = DaemonProcess(cfg, port_base, tmp_path / "logs")
    assert d.wait(60) == 2
    err = d.stderr()
    assert "security.command_key" in err and "vehicle-2.key" in err
