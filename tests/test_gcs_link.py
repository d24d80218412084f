"""The GCS link's protocols on real loopback UDP sockets, in one process: a ground station
played by the test (pymavlink's MAVLink 2 encoder, signed with the vehicle key where it
should be) against a :class:`GcsLink` whose handler is the daemon's :class:`GcsControl`
on a real follower core.

Every command path (signed, unsigned, wrong key, replayed, replayed after a restart of
the link, a forged far-future timestamp followed by a good command), the parameter round
trip, the answers to what a ground station sends on connect, the destination policy.
The daemon end to end (a real process) is ``test_gcs_daemon.py``.
"""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from conftest import signing_now

from medusa_onboard.common.clock import LockstepClock
from medusa_onboard.common.geo import LocalFrame
from medusa_onboard.daemon.gcs_control import GcsControl
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.guidance.paths import Arc, Line
from medusa_onboard.guidance.paths import Path as CentrePath
from medusa_onboard.links.gcs import GcsLink, PathMission, StreamRates, VehicleStatus
from medusa_onboard.links.signing import FrameVerifier, generate_key, setup_signing
from medusa_onboard.links.vehicle.base import MavParser, pack
from medusa_onboard.roles.commands import Command
from medusa_onboard.roles.follower import Follower
from medusa_onboard.roles.follower_config import FollowerConfig
from medusa_onboard.roles.modes import Mode

WAIT = 2.0  # s of wall time an answer may take on loopback (it takes < 1 ms)
KEY = generate_key()


class Station:
    """A ground station on a real UDP socket (sysid 255, component 190)."""

    def __init__(self, link: GcsLink, key: bytes | None = None, link_id: int = 0) -> None:
        self.link = link
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, 255, 190)
        if key is not None:
            setup_signing(self.mav, key, link_id)
        self.parser = MavParser()
        self.seen: list = []  # everything received so far

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def send(self, msg: mavlink.MAVLink_message) -> bytes:
        return self.send_raw(pack(self.mav, msg))

    def send_raw(self, frame: bytes) -> bytes:
        self.sock.sendto(frame, self.link.local_address)
        return frame

    def receive(self, done: Callable[[list], bool], timeout: float = WAIT) -> list:
        """Let the link handle what waits, collect what it answers until ``done(got)``."""
        got: list = []
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.link.poll()
            try:
                while True:
                    got += self.parser.parse_packet(self.sock.recv(65536))
            except BlockingIOError:
                pass
            if done(got):
                break
            time.sleep(0.005)
        self.seen += got
        return got

    def answer(self, kind: str, timeout: float = WAIT) -> list:
        got = self.receive(lambda g: any(m.get_type() == kind for m in g), timeout)
        return [m for m in got if m.get_type() == kind]

    def command(self, command: int, p1: float = 0.0, p2: float = 0.0) -> int:
        """COMMAND_LONG to the vehicle; the result of its COMMAND_ACK."""
        self.send(self.mav.command_long_encode(1, 1, command, 0, p1, p2, 0, 0, 0, 0, 0))
        (ack,) = self.answer("COMMAND_ACK")
        assert ack.command == command and ack.target_system == 255
        return ack.result

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def vehicle(tmp_path: Path):
    """A GcsLink of the follower (sysid 1) on a free port, its core, and a function
    making it again on the same signing state (a restart)."""
    made: list[GcsLink] = []

    def make(key: bytes | None = KEY, **kw: object) -> GcsLink:
        # the stations here are on ephemeral ports: admitted as learnt ground stations
        # (a stranger's datagrams without allow_others: test_gcs_strangers.py)
        kw.setdefault("allow_others", True)
        core = Follower(FollowerConfig())
        verifier = None if key is None else FrameVerifier(key, tmp_path / "state.json")
        link = GcsLink(1, ("127.0.0.1", 0), [], role="follower", verifier=verifier, **kw)
        link.handler = GcsControl(core, LockstepClock(), 0.5)
        link.open()
        made.append(link)
        return link

    yield make
    for link in made:
        link.close()


def core_of(link: GcsLink) -> Follower:
    return link.handler.core  # type: ignore[union-attr]


HOLD = (mavlink.MAV_CMD_DO_PAUSE_CONTINUE, 0.0)
RESUME = (mavlink.MAV_CMD_DO_PAUSE_CONTINUE, 1.0)


# --- commands ----------------------------------------------------------------------------


def test_a_signed_hold_is_accepted_and_holds_the_follower(vehicle) -> None:
    link = vehicle()
    gcs = Station(link, KEY)
    assert gcs.command(*HOLD) == mavlink.MAV_RESULT_ACCEPTED
    assert core_of(link).modes.mode is Mode.HOLD
    assert gcs.command(*RESUME) == mavlink.MAV_RESULT_ACCEPTED
    assert gcs.command(*RESUME) == mavlink.MAV_RESULT_DENIED  # not in hold: refused by the core
    assert link.stats.commands_accepted == 2 and link.stats.commands_refused == 1
    texts = [m.text for m in gcs.seen if m.get_type() == "STATUSTEXT"]
    assert len(texts) == 3 and "not in hold" in texts[-1]  # one per command, with why


def test_unsigned_and_wrongly_signed_commands_are_denied_and_counted(vehicle) -> None:
    link = vehicle()
    for key, counter in ((None, "unsigned"), (generate_key(), "bad_signature")):
        gcs = Station(link, key)
        assert gcs.command(*HOLD) == mavlink.MAV_RESULT_DENIED
        assert getattr(link.stats, counter) == 1
        gcs.close()
    assert core_of(link).modes.mode is Mode.WAITING
    assert link.stats.commands_accepted == 0


def test_a_replayed_command_is_denied(vehicle) -> None:
    link = vehicle()
    gcs = Station(link, KEY)
    frame = gcs.send(gcs.mav.command_long_encode(1, 1, *HOLD[:1], 0, HOLD[1], 0, 0, 0, 0, 0, 0))
    (ack,) = gcs.answer("COMMAND_ACK")
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    core_of(link).command(1.0, Command.RESUME)
    gcs.send_raw(frame)  # the same signed frame again
    (ack,) = gcs.answer("COMMAND_ACK")
    assert ack.result == mavlink.MAV_RESULT_DENIED and link.stats.replay == 1
    assert core_of(link).modes.mode is not Mode.HOLD


def test_a_command_replayed_after_a_restart_is_denied(vehicle) -> None:
    first = vehicle()
    gcs = Station(first, KEY)
    frame = gcs.send(gcs.mav.command_long_encode(1, 1, HOLD[0], 0, HOLD[1], 0, 0, 0, 0, 0, 0))
    assert gcs.answer("COMMAND_ACK")[0].result == mavlink.MAV_RESULT_ACCEPTED
    first.close()
    again = vehicle()  # a fresh link and core on the same signing state file
    gcs.link = again
    gcs.send_raw(frame)
    (ack,) = gcs.answer("COMMAND_ACK")
    assert ack.result == mavlink.MAV_RESULT_DENIED and again.stats.replay == 1
    assert core_of(again).modes.mode is Mode.WAITING
    assert gcs.command(*HOLD) == mavlink.MAV_RESULT_ACCEPTED  # a new signed one is fine


def test_a_forged_far_future_frame_does_not_block_the_next_good_command(vehicle) -> None:
    link = vehicle()
    forger = Station(link, generate_key(), link_id=0)  # same stream ids, wrong key
    forger.mav.signing.timestamp = signing_now(10**7)  # 116 days ahead
    assert forger.command(*HOLD) == mavlink.MAV_RESULT_DENIED
    gcs = Station(link, KEY, link_id=0)
    assert gcs.command(*HOLD) == mavlink.MAV_RESULT_ACCEPTED
    assert link.stats.bad_signature == 1


def test_without_a_key_every_command_is_denied(vehicle) -> None:
    link = vehicle(key=None)
    gcs = Station(link, KEY)
    assert gcs.command(*HOLD) == mavlink.MAV_RESULT_DENIED and link.stats.no_key == 1


@pytest.mark.parametrize(("command", "p1", "p2", "check"), [
    (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 0.0, lambda f: not f.armed),
    (mavlink.MAV_CMD_DO_FLIGHTTERMINATION, 1.0, 0.0, lambda f: f.modes.mode is Mode.ABORT),
    (mavlink.MAV_CMD_MEDUSA_SET_FORMATION_SIDE, 20.0, 0.0, lambda f: f.formation.d == 20.0),
    (mavlink.MAV_CMD_DO_SET_MODE, 1.0, 8.0, lambda f: f.modes.mode is Mode.HOLD),
])
def test_each_signed_command_reaches_the_core(vehicle, command, p1, p2, check) -> None:
    link = vehicle()
    assert Station(link, KEY).command(command, p1, p2) == mavlink.MAV_RESULT_ACCEPTED
    assert check(core_of(link))


def test_start_when_running_is_temporarily_rejected_and_set_d_out_of_bounds_denied(
        vehicle) -> None:
    link = vehicle()
    gcs = Station(link, KEY)
    assert gcs.command(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert gcs.command(mavlink.MAV_CMD_MEDUSA_SET_FORMATION_SIDE, -5.0) == \
        mavlink.MAV_RESULT_DENIED
    assert core_of(link).formation.d == 13.0


def test_requests_are_answered_unsigned_and_other_commands_unsupported(vehicle) -> None:
    link = vehicle()
    gcs = Station(link)  # no key: reading needs none
    assert gcs.command(mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1.0) == \
        mavlink.MAV_RESULT_ACCEPTED
    gcs.receive(lambda g: False, timeout=0.1)
    (ver,) = [m for m in gcs.seen if m.get_type() == "AUTOPILOT_VERSION"]
    assert ver.uid == 1 and ver.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE,
                       mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == mavlink.MAV_RESULT_ACCEPTED
    assert gcs.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH) == mavlink.MAV_RESULT_UNSUPPORTED
    assert link.stats.unsigned == 0


# --- parameters --------------------------------------------------------------------------


def param_set(gcs: Station, pid: str, value: float):
    gcs.send(gcs.mav.param_set_encode(1, 1, pid.encode(), value,
                                      mavlink.MAV_PARAM_TYPE_REAL32))
    return [p for p in gcs.answer("PARAM_VALUE") if p.param_id == pid][-1]


def test_parameter_round_trip_set_read_back_in_force_and_refused_out_of_bounds(vehicle) -> None:
    link = vehicle()
    gcs = Station(link, KEY)
    gcs.send(gcs.mav.param_request_list_encode(1, 1))
    got = gcs.receive(lambda g: sum(m.get_type() == "PARAM_VALUE" for m in g) >= 3)
    params = {m.param_id: m for m in got if m.get_type() == "PARAM_VALUE"}
    count = next(iter(params.values())).param_count
    assert len(params) == count and sorted(m.param_index for m in params.values()) == \
        list(range(count))
    assert params["FORM_KHP"].param_value == pytest.approx(0.25)

    pv = param_set(gcs, "FORM_KHP", 0.1)
    assert pv.param_value == pytest.approx(0.1) and core_of(link).formation.g.khp == \
        pytest.approx(0.1)  # in force at once
    gcs.send(gcs.mav.param_request_read_encode(1, 1, b"FORM_KHP", -1))
    (back,) = gcs.answer("PARAM_VALUE")
    assert back.param_value == pytest.approx(0.1)

    pv = param_set(gcs, "FORM_KHP", -1.0)  # out of bounds (khp > 0): the value in force
    assert pv.param_value == pytest.approx(0.1) and core_of(link).formation.g.khp == \
        pytest.approx(0.1)
    pv = param_set(gcs, "FORM_KI", 1.0)  # the model's validator: ki < sqrt(3)/8 ksp
    assert pv.param_value == pytest.approx(0.004)
    assert link.stats.param_sets_accepted == 1 and link.stats.param_sets_refused == 2
    texts = [m.text for m in gcs.seen if m.get_type() == "STATUSTEXT"]
    assert any("FORM_KI" in t and "refused" in t for t in texts)


def test_an_unsigned_parameter_set_is_refused_with_the_value_in_force(vehicle) -> None:
    link = vehicle()
    pv = param_set(Station(link), "FORM_KHP", 0.1)
    assert pv.param_value == pytest.approx(0.25) and core_of(link).formation.g.khp == 0.25
    assert link.stats.unsigned == 1


# --- what a ground station sends on connect --------------------------------------------------


def test_mavftp_gets_a_nak_at_once(vehicle) -> None:
    link = vehicle()
    gcs = Station(link)
    req = bytearray(251)
    req[0:2] = (7).to_bytes(2, "little")
    req[3] = 4  # OpenFileRO
    gcs.send(gcs.mav.file_transfer_protocol_encode(0, 1, 1, list(req)))
    (nak,) = gcs.answer("FILE_TRANSFER_PROTOCOL")
    p = bytes(nak.payload)
    assert (p[0] | p[1] << 8, p[3], p[5], p[12]) == (8, 129, 4, 10)  # seq+1, NAK, req, ENOENT


def test_the_path_is_served_as_a_read_only_mission(vehicle) -> None:
    path = CentrePath([Line((0.0, 0.0), (0.0, 60.0)), Arc((-20.0, 60.0), 20.0, 0.0, math.pi)])
    mission = PathMission(path, LocalFrame())
    link = vehicle(mission=mission)
    gcs = Station(link)
    gcs.send(gcs.mav.mission_request_list_encode(1, 1, 0))
    (count,) = gcs.answer("MISSION_COUNT")
    assert count.count == len(mission) == 4  # start, end of the line, arc middle, arc end
    items = []
    for seq in range(count.count):
        gcs.send(gcs.mav.mission_request_int_encode(1, 1, seq, 0))
        items += gcs.answer("MISSION_ITEM_INT")
    xy = [LocalFrame().from_latlon_e7(i.x, i.y) for i in items]
    assert xy[1] == pytest.approx((0.0, 60.0), abs=0.02)
    assert xy[3] == pytest.approx((-40.0, 60.0), abs=0.02)
    assert mission.seq_at(30.0) == 1 and mission.seq_at(1e9) == 3
    gcs.send(gcs.mav.mission_request_list_encode(1, 1, mavlink.MAV_MISSION_TYPE_FENCE))
    assert gcs.answer("MISSION_COUNT")[0].count == 0
    gcs.send(gcs.mav.mission_count_encode(1, 1, 3, 0))  # an upload
    assert gcs.answer("MISSION_ACK")[0].type == mavlink.MAV_MISSION_DENIED


def test_garbage_and_messages_for_another_system_are_ignored(vehicle) -> None:
    link = vehicle()
    gcs = Station(link, KEY)
    gcs.send_raw(b"\xfd\x09\x00garbage" * 20)
    gcs.send(gcs.mav.command_long_encode(2, 1, HOLD[0], 0, 0, 0, 0, 0, 0, 0, 0))
    assert gcs.receive(lambda g: False, timeout=0.2) == []
    assert link.stats.malformed == 1 and link.stats.ignored == 1
    assert core_of(link).modes.mode is Mode.WAITING


# --- telemetry and destinations ----------------------------------------------------------------


def status(t: float) -> VehicleStatus:
    return VehicleStatus(t=t, heading=0.5, yaw_rate=0.0, surge=0.4, position=(10.0, 20.0),
                         position_sd=1.5, values={"q_x": -11.0})


def test_telemetry_only_to_the_configured_station_unless_others_are_allowed(vehicle) -> None:
    wall = [0.0]
    for allow in (False, True):
        target = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        target.bind(("127.0.0.1", 0))
        link = GcsLink(1, ("127.0.0.1", 0), [target.getsockname()], role="follower",
                       allow_others=allow,
                       peer_timeout=5.0, wall_clock=lambda: wall[0])
        link.open()
        other = Station(link)
        other.send(other.mav.heartbeat_encode(6, 8, 0, 0, 4))
        other.receive(lambda g: False, timeout=0.1)
        link.publish(status(0.0))
        target.settimeout(WAIT)
        assert MavParser().parse_packet(target.recv(65536))  # the configured one: always
        got_other = other.receive(lambda g: bool(g), timeout=0.3)
        assert bool(got_other) is allow
        if allow:  # silent for longer than peer_timeout: dropped
            wall[0] = 6.0
            link.heartbeat()
            assert link.targets == [target.getsockname()] and link.stats.peers_dropped == 1
        link.close()
        target.close()


def test_the_follower_reports_its_estimate_as_position_and_no_gnss(vehicle) -> None:
    target = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target.bind(("127.0.0.1", 0))
    link = GcsLink(1, ("127.0.0.1", 0), [target.getsockname()], role="follower",
                   rates=StreamRates(sys_status=0.0))
    link.open()
    link.publish(status(0.0))
    msgs = {m.get_type(): m for m in MavParser().parse_packet(target.recv(65536))}
    link.close()
    target.close()
    assert "SYS_STATUS" not in msgs  # rate 0: off
    x, y = LocalFrame().from_latlon_e7(msgs["GLOBAL_POSITION_INT"].lat,
                                       msgs["GLOBAL_POSITION_INT"].lon)
    assert (x, y) == pytest.approx((10.0, 20.0), abs=0.02)
    gps = msgs["GPS_RAW_INT"]
    assert gps.fix_type == mavlink.GPS_FIX_TYPE_NO_GPS and gps.h_acc == 1500
    assert msgs["VFR_HUD"].airspeed == pytest.approx(0.4)
    assert msgs["NAMED_VALUE_FLOAT"].name == "q_x"


def test_command_int_and_set_mode_work_like_command_long(vehicle) -> None:
    link = vehicle()
    gcs = Station(link, KEY)
    gcs.send(gcs.mav.command_int_encode(1, 1, 0, mavlink.MAV_CMD_DO_PAUSE_CONTINUE, 0, 0,
                                        0, 0, 0, 0, 0, 0, 0))
    (ack,) = gcs.answer("COMMAND_ACK")
    assert (ack.command, ack.result) == (mavlink.MAV_CMD_DO_PAUSE_CONTINUE,
                                         mavlink.MAV_RESULT_ACCEPTED)
    assert core_of(link).modes.mode is Mode.HOLD
    gcs.send(gcs.mav.set_mode_encode(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                     mavlink.MEDUSA_FOLLOWER_MODE_RECOVERING))
    (ack,) = gcs.answer("COMMAND_ACK")  # SET_MODE has no ack of its own: COMMAND_ACK 11
    assert (ack.command, ack.result) == (11, mavlink.MAV_RESULT_ACCEPTED)
    assert core_of(link).modes.mode is Mode.WAITING  # held before any range: back to waiting
    gcs.send(gcs.mav.set_mode_encode(1, 1, mavlink.MEDUSA_FOLLOWER_MODE_IN_FORMATION))
    assert gcs.answer("COMMAND_ACK")[0].result == mavlink.MAV_RESULT_DENIED
