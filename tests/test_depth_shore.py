"""Depth to shore: the follower's own telemetry on real loopback UDP and in the .tlog
(read by pymavlink's mavlogdump.py), the leader core keeping the depth its pings carry,
the monitor's model, table and plot on frames from the real encoders.

The relay through a real leader daemon is ``test_depth_relay_daemon.py``.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pymavlink
import pytest

from medusa_onboard.acoustics.messages import AcousticCodec, RangePing
from medusa_onboard.common.geo import LocalFrame
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.guidance.paths import Line
from medusa_onboard.guidance.paths import Path as CentrePath
from medusa_onboard.links.gcs import ACTIVE, GcsLink, VehicleStatus
from medusa_onboard.links.gcs.sea_pressure import depth_of_pressure, pressure_of_depth
from medusa_onboard.links.gcs.stream import stream_messages
from medusa_onboard.links.tlog import TlogWriter
from medusa_onboard.links.vehicle.base import MavParser, pack
from medusa_onboard.monitor.app import vehicle_row
from medusa_onboard.monitor.fleet import FleetModel
from medusa_onboard.monitor.plot import DEPTH_FIGURE, FIGURES, series, write_figures
from medusa_onboard.roles.core_io import NavSample
from medusa_onboard.roles.leader import Leader, LeaderCoreConfig

MAVLOGDUMP = Path(pymavlink.__file__).parent / "tools" / "mavlogdump.py"
T0 = 1_700_000_000.0  # a Unix time [s] for the .tlog stamps
DEPTH = 12.3  # [m]


def follower_status(t: float, depth: float | None) -> VehicleStatus:
    return VehicleStatus(t=t, heading=0.5, yaw_rate=0.0, surge=0.4, position=(10.0, 20.0),
                         position_sd=1.5, depth=depth)


def telemetry(tmp_path: Path, depth: float | None) -> tuple[dict[str, object], Path]:
    """One HEARTBEAT and one burst of the follower's telemetry received by a ground
    station on loopback UDP: {type: message}, and the .tlog of what the link sent."""
    station = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    station.bind(("127.0.0.1", 0))
    station.settimeout(2.0)
    tlog = tmp_path / "follower.tlog"
    writer = TlogWriter(tlog)
    link = GcsLink(1, ("127.0.0.1", 0), [station.getsockname()], role="follower",
                   tap=lambda frame: writer.write(frame, int(T0 * 1e6)))
    link.open()
    try:
        link.heartbeat(ACTIVE)
        assert link.publish(follower_status(3.0, depth))
        parser, got = MavParser(), {}
        while "ATTITUDE" not in got:
            for m in parser.parse_packet(station.recv(65536)):
                got[m.get_type()] = m
    finally:
        link.close()
        station.close()
        writer.close()
    return got, tlog


def test_the_follower_telemetry_says_its_depth_and_the_tlog_carries_it(tmp_path: Path) -> None:
    got, tlog = telemetry(tmp_path, DEPTH)
    pos, hud, press = got["GLOBAL_POSITION_INT"], got["VFR_HUD"], got["SCALED_PRESSURE"]
    assert pos.alt == pos.relative_alt == -12300  # mm, minus the depth
    assert hud.alt == pytest.approx(-DEPTH)
    # 1025 kg/m^3 * 9.80665 m/s^2 * 12.3 m = 1236.37 hPa above 1013.25 hPa
    assert press.press_abs == pytest.approx(1013.25 + 1025 * 9.80665 * DEPTH / 100, abs=1e-3)
    assert press.press_abs == pytest.approx(2249.62, abs=0.01)
    # a standard tool reads it from the .tlog, without our dialect
    res = subprocess.run([sys.executable, str(MAVLOGDUMP), "--format", "json", "--types",
                          "GLOBAL_POSITION_INT,VFR_HUD,SCALED_PRESSURE", str(tlog)],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    dump = {d["meta"]["type"]: d["data"] for d in map(json.loads, res.stdout.splitlines())
            if d}
    assert dump["GLOBAL_POSITION_INT"]["relative_alt"] == -12300
    assert dump["GLOBAL_POSITION_INT"]["alt"] == -12300
    assert dump["VFR_HUD"]["alt"] == pytest.approx(-DEPTH)
    assert depth_of_pressure(dump["SCALED_PRESSURE"]["press_abs"]) == pytest.approx(DEPTH,
                                                                                 abs=1e-4)
    # and the monitor, fed the same frames
    model = FleetModel()
    for t, m in enumerate(got.values()):
        model.update(m, float(t))
    d = model.depth_of(model.vehicles[1])
    assert d is not None and d.depth == pytest.approx(DEPTH, abs=1e-4) and d.via == 1


def test_without_a_depth_the_telemetry_is_what_it_was(tmp_path: Path) -> None:
    got, _ = telemetry(tmp_path, None)
    assert "SCALED_PRESSURE" not in got
    assert got["GLOBAL_POSITION_INT"].alt == got["GLOBAL_POSITION_INT"].relative_alt == 0
    assert got["VFR_HUD"].alt == 0.0


def test_the_pressure_conversion_round_trips_and_is_a_metre_per_dbar() -> None:
    assert pressure_of_depth(0.0) == 1013.25
    assert depth_of_pressure(1013.25 + 100.0) == pytest.approx(0.99485, abs=1e-5)  # 1 dbar
    for d in (0.0, 0.37, 12.3, 99.9):
        assert depth_of_pressure(pressure_of_depth(d)) == pytest.approx(d, abs=1e-9)


def test_a_leader_keeps_the_last_depth_a_ping_carried_and_its_time() -> None:
    leader = Leader(LeaderCoreConfig(), 2, CentrePath([Line((0.0, 0.0), (100.0, 0.0))]),
                    lateral=-5.0, v_d=0.5, neighbours=(3,))
    leader.on_sensors(NavSample(t=0.0, heading=0.0, yaw_rate=0.0, surge=0.0, x=0.0, y=-5.0))
    follower = AcousticCodec(1, known_systems=(2, 3))
    leader.on_packet(1.0, 1.0, follower.encode(RangePing(1, 3, 0, status=2)))
    assert leader.follower_depth is None and leader.follower_depth_heard is None
    leader.on_packet(5.0, 5.0, follower.encode(RangePing(1, 3, 1, status=2, depth=DEPTH)))
    assert (leader.follower_depth, leader.follower_depth_heard) == (12.25, 5.0)
    leader.on_packet(9.0, 9.0, follower.encode(RangePing(1, 2, 2, status=3)))  # none: kept
    assert (leader.follower_depth, leader.follower_depth_heard) == (12.25, 5.0)
    assert leader.follower_heard == 9.0 and leader.follower_code == 3


def frames(sysid: int, st: VehicleStatus, groups: list[str]) -> list:
    """The messages the GCS link would send for ``st``, as a ground station decodes them."""
    mav = mavlink.MAVLink(None, sysid, 1)
    rx = mavlink.MAVLink(None)
    return [rx.decode(bytearray(pack(mav, m)))
            for m in stream_messages(mav, st, groups, LocalFrame())]


def heartbeat(sysid: int) -> object:
    kind = mavlink.MAV_TYPE_SUBMARINE if sysid == 1 else mavlink.MAV_TYPE_SURFACE_BOAT
    mav = mavlink.MAVLink(None, sysid, 1)
    return mavlink.MAVLink(None).decode(bytearray(pack(mav, mav.heartbeat_encode(
        kind, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, mavlink.MAV_STATE_ACTIVE))))


def relayed_status(t: float, depth: float, heard: float) -> VehicleStatus:
    return VehicleStatus(t=t, heading=0.0, yaw_rate=0.0, surge=0.5, position=(0.0, 0.0),
                         gnss=True, values={"f_mode": 3, "f_heard": heard, "f_depth": depth,
                                            "f_depth_t": heard})


def test_the_monitor_shows_the_follower_depth_own_or_relayed_with_its_age() -> None:
    model = FleetModel()
    for s in (1, 2, 3):
        model.update(heartbeat(s), 40.0)
    f = model.vehicles[1]
    assert model.depth_of(f) is None
    assert vehicle_row(f, 40.0, 5.0, None)[10] == "-"
    # leader 2 at its vehicle time 103 s relays a ping heard at 100 s; received at 50 s
    for m in frames(2, relayed_status(103.0, 12.25, 100.0), ["named_values"]):
        model.update(m, 50.0)
    d = model.depth_of(f)
    assert (d.depth, d.t, d.via) == (12.25, 47.0, 2)
    assert vehicle_row(f, 52.0, 5.0, d)[10] == "12.2 r2 5s"
    assert model.formation().depth == model.formation().relayed_depth == d
    # the follower's own telemetry, newer: it wins; the relayed one stays on the panel
    for m in frames(1, follower_status(60.0, 20.0), ["pressure", "position"]):
        model.update(m, 51.0)
    d = model.depth_of(f)
    assert d.via == 1 and d.depth == pytest.approx(20.0, abs=1e-4) and d.t == 51.0
    assert vehicle_row(f, 53.0, 5.0, d)[10] == "20.0 2s"
    assert model.formation().relayed_depth.via == 2
    # leader 3 relays a later ping: newer than the follower's own
    for m in frames(3, relayed_status(200.0, 21.0, 199.5), ["named_values"]):
        model.update(m, 52.0)
    assert model.depth_of(f).via == 3 and model.depth_of(f).t == 51.5
    assert model.depth_of(model.vehicles[2]) is None  # a leader: its own, none


def test_the_plot_draws_the_depth_when_the_log_has_one(tmp_path: Path) -> None:
    path = tmp_path / "dive.tlog"
    w = TlogWriter(path)
    for k in range(20):
        t = T0 + 0.5 * k
        batch = [heartbeat(1), heartbeat(2),
                 *frames(1, follower_status(0.5 * k, 0.1 * k), ["position", "pressure"]),
                 *frames(2, relayed_status(0.5 * k, 0.25 * (k // 4), 0.5 * k - 1.0),
                         ["position", "named_values"])]
        for m in batch:
            w.write(m.get_msgbuf(), int(t * 1e6))
    w.close()
    s = series(path)
    assert [d for _, d in s.depths[1]] == pytest.approx([0.1 * k for k in range(20)], abs=1e-4)
    assert s.relayed_depths[(2, 1)][0] == pytest.approx((-1.0, 0.0))  # at its ping: 1 s before
    files = write_figures(path, tmp_path / "fig")
    assert [f.name for f in files] == [*FIGURES, DEPTH_FIGURE]
    assert (tmp_path / "fig" / DEPTH_FIGURE).stat().st_size > 10_000
