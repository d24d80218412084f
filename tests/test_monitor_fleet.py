"""The ground station's fleet model on hand-made MAVLink messages."""

from __future__ import annotations

import math

import pytest

from medusa_onboard.common.geo import LocalFrame
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.monitor.fleet import FleetModel, Thresholds
from medusa_onboard.monitor.names import FOLLOWER_MODES, LEADER_MODES, mode_name

FRAME = LocalFrame()
CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def msg(sysid: int, build, compid: int = 1) -> mavlink.MAVLink_message:
    """The message ``build(mav)`` encodes, as received: packed by ``sysid``, then decoded."""
    mav = mavlink.MAVLink(None, sysid, compid)
    return mavlink.MAVLink(None).decode(bytearray(build(mav).pack(mav)))


def heartbeat(sysid: int, mode: int, base: int = CUSTOM, mav_type: int | None = None,
              compid: int = 1) -> mavlink.MAVLink_message:
    kind = mav_type if mav_type is not None else (
        mavlink.MAV_TYPE_SUBMARINE if sysid == 1 else mavlink.MAV_TYPE_SURFACE_BOAT)
    return msg(sysid, lambda m: m.heartbeat_encode(kind, mavlink.MAV_AUTOPILOT_GENERIC, base,
                                                   mode, mavlink.MAV_STATE_ACTIVE), compid)


def position(sysid: int, north: float, east: float, vx: int = 0, vy: int = 0,
             hdg: int = 0xFFFF) -> mavlink.MAVLink_message:
    lat, lon = FRAME.to_latlon_e7(north, east)
    return msg(sysid, lambda m: m.global_position_int_encode(0, lat, lon, 0, 0, vx, vy, 0, hdg))


def value(sysid: int, name: str, v: float) -> mavlink.MAVLink_message:
    return msg(sysid, lambda m: m.named_value_float_encode(0, name.encode(), v))


def fleet(t: float = 0.0) -> FleetModel:
    """A model that has heard the three vehicles' HEARTBEATs at ``t``."""
    model = FleetModel()
    model.update(heartbeat(1, mavlink.MEDUSA_FOLLOWER_MODE_IN_FORMATION, CUSTOM | ARMED), t)
    model.update(heartbeat(2, mavlink.MEDUSA_LEADER_MODE_FOLLOWING), t)
    model.update(heartbeat(3, mavlink.MEDUSA_LEADER_MODE_FOLLOWING), t)
    return model


def test_mode_names_come_from_the_dialect_enums() -> None:
    assert FOLLOWER_MODES[mavlink.MEDUSA_FOLLOWER_MODE_IN_FORMATION] == "in_formation"
    assert LEADER_MODES[mavlink.MEDUSA_LEADER_MODE_PAUSED] == "paused"
    assert "enum_end" not in {*FOLLOWER_MODES.values(), *LEADER_MODES.values()}
    assert mode_name("follower", 200) == "mode 200"
    assert mode_name("leader", None) == "-"


def test_vehicles_from_heartbeats_with_type_role_mode_and_armed() -> None:
    model = FleetModel()
    assert model.update(value(1, "eps_hat", 1.0), 0.0) is None  # before its HEARTBEAT
    assert model.update(heartbeat(1, 3, mav_type=mavlink.MAV_TYPE_SUBMARINE, compid=2), 0.0) \
        is None  # not component 1
    gcs = msg(255, lambda m: m.heartbeat_encode(mavlink.MAV_TYPE_GCS,
                                                mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4))
    assert model.update(gcs, 0.0) is None and 255 in model.ground_stations
    model = fleet(1.0)
    assert sorted(model.vehicles) == [1, 2, 3] and model.ignored == 0
    f, ld = model.vehicles[1], model.vehicles[2]
    assert (f.role, f.mode, f.armed) == ("follower", "in_formation", True)
    assert (ld.role, ld.mode, ld.armed) == ("leader", "following", False)
    model.update(heartbeat(1, 5, base=0), 2.0)  # custom mode flag off: mode not given
    assert f.mode == "-" and f.last_heard == 2.0


def test_position_heading_and_speed() -> None:
    model = fleet()
    v = model.vehicles[2]
    model.update(position(2, 10.0, -20.0, vx=30, vy=40, hdg=9000), 1.0)
    assert v.x == pytest.approx(10.0, abs=0.02) and v.y == pytest.approx(-20.0, abs=0.02)
    assert v.lat == pytest.approx(38.7634, abs=1e-3) and v.lon == pytest.approx(-9.0946, abs=1e-3)
    assert v.speed == pytest.approx(0.5) and v.heading == pytest.approx(math.pi / 2)
    model.update(msg(2, lambda m: m.global_position_int_encode(0, 0, 0, 0, 0, 0, 0, 0, 0)), 1.5)
    assert v.x == pytest.approx(10.0, abs=0.02)  # 0/0 is "no position", not the Gulf of Guinea
    model.update(msg(2, lambda m: m.attitude_encode(0, 0, 0, -math.pi / 4, 0, 0, 0)), 2.0)
    assert v.heading == pytest.approx(7 * math.pi / 4)
    model.update(msg(2, lambda m: m.vfr_hud_encode(0.6, 0.7, 180, 0, 0, 0)), 3.0)
    model.update(position(2, 10.0, -20.0, vx=100, vy=0), 4.0)
    assert v.speed == pytest.approx(0.7)  # VFR_HUD's ground speed wins once heard


def test_link_quality_drop_rate_and_message_rate() -> None:
    model = FleetModel(Thresholds(rate_window=5.0))
    model.update(heartbeat(2, 2), 0.0)
    v = model.vehicles[2]

    def sys_status(drop: int) -> mavlink.MAVLink_message:
        return msg(2, lambda m: m.sys_status_encode(0, 0, 0, 0, 0, -1, -1, drop, 0, 0, 0, 0, 0))

    model.update(sys_status(2500), 0.5)
    assert v.drop_rate == pytest.approx(0.25)
    model.update(sys_status(0xFFFF), 0.6)
    assert v.drop_rate is None
    for k in range(100):  # 10 messages/s from 1 s to 10.9 s
        model.update(value(2, "gamma", k), 1.0 + 0.1 * k)
    assert v.rate(10.95, 5.0) == pytest.approx(10.0, abs=0.3)
    assert v.rate(30.0, 5.0) == 0.0


def test_formation_panel_values_and_range_success() -> None:
    model = fleet()
    assert model.formation().eps is None and model.formation().range_success is None
    for name, v in (("eps_hat", 0.4), ("delta_hat", -1.2), ("rng_ok", 30), ("rng_tout", 10),
                    ("pos_sd", 0.6)):
        model.update(value(1, name, v), 1.0)
    f = model.formation()
    assert (f.follower, f.leaders) == (1, (2, 3))
    assert (f.eps, f.delta, f.pos_sd) == (pytest.approx(0.4), pytest.approx(-1.2),
                                          pytest.approx(0.6))
    assert f.range_success == pytest.approx(0.75) and (f.ranges_ok, f.ranges_timeout) == (30, 10)


def test_follower_position_reconstructed_on_the_leaders_fixes() -> None:
    model = fleet()
    # formation heading east: port leader 2 north of the midpoint, starboard leader 3 south
    model.update(position(2, 106.5, 200.0), 1.0)
    model.update(position(3, 93.5, 200.0), 1.0)
    assert model.reconstructed() is None  # q not known yet
    model.update(value(1, "psi_f_hat", math.pi / 2), 1.0)
    model.update(value(1, "q_x", -11.0), 1.0)
    model.update(value(1, "q_y", 2.0), 1.0)  # 2 m to starboard of the formation: south
    north, east = model.reconstructed()
    assert north == pytest.approx(98.0, abs=0.03) and east == pytest.approx(189.0, abs=0.03)
    model.update(value(1, "psi_f_hat", 0.0), 2.0)  # heading north: starboard is east
    north, east = model.formation().reconstructed
    assert north == pytest.approx(89.0, abs=0.03) and east == pytest.approx(202.0, abs=0.03)


def test_alerts_stale_vehicle_stale_ranges_and_modes() -> None:
    model = FleetModel(Thresholds(stale_after=5.0, ranges_stale_after=30.0))
    for t in range(0, 40):
        model.update(heartbeat(1, mavlink.MEDUSA_FOLLOWER_MODE_IN_FORMATION), t)
        model.update(heartbeat(2, mavlink.MEDUSA_LEADER_MODE_FOLLOWING), t)
        if t <= 10:
            model.update(heartbeat(3, mavlink.MEDUSA_LEADER_MODE_FOLLOWING), t)
        model.update(value(1, "rng_ok", min(t, 5)), t)  # no range after t = 5 s
    kinds = {(a.sysid, a.kind) for a in model.alerts(39.0)}
    assert kinds == {(3, "stale"), (1, "ranges")}
    text = {a.kind: a.text for a in model.alerts(39.0)}
    assert text["stale"] == "leader 3 not heard for 29 s" and "no new range for 34 s" in \
        text["ranges"]
    assert {a.kind for a in model.alerts(20.0)} == {"stale"}  # ranges 15 s old: fine
    model.update(heartbeat(1, mavlink.MEDUSA_FOLLOWER_MODE_LOST), 40.0)
    assert (1, "mode") in {(a.sysid, a.kind) for a in model.alerts(40.0)}
    model.update(heartbeat(1, mavlink.MEDUSA_FOLLOWER_MODE_ABORT), 41.0)
    assert "follower 1 in mode abort" in [a.text for a in model.alerts(41.0)]


def test_no_range_at_all_is_an_alert_after_the_bound() -> None:
    model = fleet(0.0)
    model.update(value(1, "rng_ok", 0), 0.0)
    model.update(heartbeat(1, mavlink.MEDUSA_FOLLOWER_MODE_WAITING), 31.0)
    assert [a.text for a in model.alerts(31.0) if a.kind == "ranges"] == [
        "no range yet for 31 s"]


def test_statustext_and_command_ack_go_to_the_log() -> None:
    model = fleet()
    model.update(msg(1, lambda m: m.statustext_encode(mavlink.MAV_SEVERITY_WARNING,
                                                      b"lost: no range for 12.1 s")), 5.0)
    model.update(msg(1, lambda m: m.command_ack_encode(
        mavlink.MAV_CMD_DO_PAUSE_CONTINUE, mavlink.MAV_RESULT_ACCEPTED, 0, 0, 255, 190)), 6.0)
    model.update(msg(2, lambda m: m.command_ack_encode(
        mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_RESULT_DENIED, 0, 0, 255, 190)), 7.0)
    assert [(e.t, e.sysid, e.kind, e.text) for e in model.log] == [
        (5.0, 1, "status", "lost: no range for 12.1 s"),
        (6.0, 1, "ack", "DO_PAUSE_CONTINUE: ACCEPTED"),
        (7.0, 2, "ack", "COMPONENT_ARM_DISARM: DENIED"),
    ]
    assert model.log_count == 3 and model.log[2].severity == mavlink.MAV_SEVERITY_WARNING
    assert [(a.sysid, a.command, a.result_name) for a in model.acks] == [
        (1, mavlink.MAV_CMD_DO_PAUSE_CONTINUE, "ACCEPTED"),
        (2, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, "DENIED")]


def test_follower_mode_relayed_by_the_leaders_latest_hearing() -> None:
    model = fleet()
    model.update(value(2, "f_mode", mavlink.MEDUSA_FOLLOWER_MODE_IN_FORMATION), 1.0)
    model.update(value(2, "f_heard", 100.0), 1.0)
    model.update(value(3, "f_mode", mavlink.MEDUSA_FOLLOWER_MODE_LOST), 1.0)
    model.update(value(3, "f_heard", 104.0), 1.0)
    assert model.formation().relayed_mode == "lost"  # leader 3 heard it last
    model.update(value(3, "f_mode", 0), 2.0)  # 0: not heard
    assert model.formation().relayed_mode == "in_formation"
