"""The monitor's telemetry gate on real loopback sockets (issue 16 item 12): a vehicle's
real :class:`GcsLink` signing its frames, a forger's socket sending a fake abort HEARTBEAT
and STATUSTEXT as vehicle 1, and the monitor's :class:`LiveSource` on ``udpin``.

With the vehicle's key the forged frames never reach the dashboard (counted), and a command
goes to the vehicle's socket only, never to the forger's. Without it everything is shown,
marked ``unsigned``, and frames from a second address are marked ``+addr``.
"""

from __future__ import annotations

import socket
import time
from pathlib import Path

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.gcs import GcsLink
from medusa_onboard.links.signing import vehicle_key_path, write_key_file
from medusa_onboard.links.vehicle.base import pack
from medusa_onboard.monitor.commands import CommandSigner
from medusa_onboard.monitor.fleet import FleetModel
from medusa_onboard.monitor.sources import LiveSource
from medusa_onboard.monitor.trust import TelemetryGate


def _forger(to: tuple[str, int]) -> socket.socket:
    """A socket that sends an abort HEARTBEAT and a STATUSTEXT "abort" as vehicle 1."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.3)
    mav = mavlink.MAVLink(None, 1, 1)
    s.sendto(pack(mav, mav.heartbeat_encode(
        mavlink.MAV_TYPE_SUBMARINE, 8, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        mavlink.MEDUSA_FOLLOWER_MODE_ABORT, mavlink.MAV_STATE_FLIGHT_TERMINATION)), to)
    s.sendto(pack(mav, mav.statustext_encode(2, b"abort: forged")), to)
    return s


def _poll(source: LiveSource, model: FleetModel, seconds: float = 0.5) -> list:
    got: list = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for t, m in source.poll():
            got.append(m)
            model.update(m, t, trust=source.trust(m.get_srcSystem()))
        time.sleep(0.01)
    return got


def _vehicle(to: tuple[str, int], key: bytes | None) -> GcsLink:
    link = GcsLink(1, ("127.0.0.1", 0), [to], role="follower")
    link.custom_mode = mavlink.MEDUSA_FOLLOWER_MODE_IN_FORMATION
    link.open()
    if key is not None:
        link.sign(key, None)
    return link


def test_with_the_key_forged_telemetry_is_dropped_and_commands_go_to_the_vehicle_only(
        tmp_path: Path, udp_port) -> None:
    port = udp_port()
    key = write_key_file(vehicle_key_path(tmp_path, 1))
    source = LiveSource(f"udpin:127.0.0.1:{port}", None, gate=TelemetryGate(tmp_path))
    model = FleetModel()
    vehicle = _vehicle(("127.0.0.1", port), key)
    forger = _forger(("127.0.0.1", port))
    try:
        vehicle.heartbeat()
        vehicle.statustext("in formation")
        got = _poll(source, model)
        assert [m.get_type() for m in got] == ["HEARTBEAT", "STATUSTEXT"]
        assert source.refused == 2
        v = model.vehicles[1]
        assert v.mode == "in_formation" and v.trust == "signed !2"
        assert [e.text for e in model.log] == ["in formation"]
        # a signed command goes to the vehicle's address, not the forger's
        frame = CommandSigner(tmp_path).encode(1, "hold")
        assert source.send_command(1, frame) is None
        assert source.send_command(3, frame) is not None  # never heard: no address
        vehicle.poll()
        assert vehicle.stats.frames_in >= 1  # its HEARTBEAT, the command
        forger.settimeout(0.3)
        try:
            data = forger.recv(65535)
        except TimeoutError:
            data = b""
        assert data == b""  # neither the command nor the monitor's HEARTBEAT
    finally:
        vehicle.close()
        forger.close()
        source.close()


def test_without_the_key_telemetry_is_shown_marked_unsigned_and_other_addresses_marked(
        tmp_path: Path, udp_port) -> None:
    port = udp_port()
    source = LiveSource(f"udpin:127.0.0.1:{port}", None, gate=TelemetryGate(None))
    model = FleetModel()
    vehicle = _vehicle(("127.0.0.1", port), None)
    try:
        vehicle.heartbeat()
        _poll(source, model, 0.3)
        assert model.vehicles[1].trust == "unsigned"
        forger = _forger(("127.0.0.1", port))
        _poll(source, model, 0.3)
        forger.close()
        assert model.vehicles[1].trust == "unsigned +addr"
        assert source.gate.vehicles[1].other_address == 2
        assert source.send_command(1, b"\xfd") is not None  # nothing verified: no address
    finally:
        vehicle.close()
        source.close()


def test_two_monitors_sign_on_their_own_link_ids_and_keep_their_stamps(tmp_path: Path) -> None:
    write_key_file(vehicle_key_path(tmp_path, 1))
    a = CommandSigner(tmp_path, link_id=7, state_dir=tmp_path / "state")
    b = CommandSigner(tmp_path, link_id=9)
    fa, fb = a.encode(1, "hold"), b.encode(1, "hold")
    assert (fa[-13], fb[-13]) == (7, 9)
    saved = tmp_path / "state" / "monitor-link7.vehicle-1.tx-signing.json"
    assert saved.exists()
    # a restart of a on a clock an hour behind still signs past its last stamp
    behind = CommandSigner(tmp_path, lambda: time.time() - 3600, link_id=7,
                           state_dir=tmp_path / "state")
    later = behind.encode(1, "hold")
    assert int.from_bytes(later[-12:-6], "little") > int.from_bytes(fa[-12:-6], "little")
    assert len({CommandSigner(tmp_path).link_id for _ in range(20)}) > 1  # random


def test_a_vehicle_whose_clock_is_an_hour_off_is_still_verified_and_shown(
        tmp_path: Path, udp_port) -> None:
    """The monitor's windows are a day: a vehicle an hour behind (no time sync yet) is
    shown, its frames verified; the same frame again (a replay) is dropped."""
    port = udp_port()
    key = write_key_file(vehicle_key_path(tmp_path, 1))
    gate = TelemetryGate(tmp_path, clock=lambda: time.time() + 3600.0)
    source = LiveSource(f"udpin:127.0.0.1:{port}", None, gate=gate)
    model = FleetModel()
    vehicle = _vehicle(("127.0.0.1", port), key)
    frames: list[bytes] = []
    vehicle.tap = frames.append
    try:
        vehicle.heartbeat()
        assert [m.get_type() for m in _poll(source, model, 0.3)] == ["HEARTBEAT"]
        assert model.vehicles[1].trust == "signed"
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(frames[0], ("127.0.0.1", port))
        assert _poll(source, model, 0.3) == [] and source.refused == 1
    finally:
        vehicle.close()
        source.close()
