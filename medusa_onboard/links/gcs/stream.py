"""The periodic telemetry of a vehicle: what each standard message says (pure encoders).

:class:`VehicleStatus` is the snapshot the daemon hands over (vehicle time, navigation,
position and its source, mode, progress, link figures); :func:`stream_messages` turns it
into the messages due, each group at its own rate (:class:`StreamRates`, Hz of vehicle
time, 0 = off):

- ``ATTITUDE``: roll = pitch = 0, yaw = heading [rad, NED], yawspeed [rad/s];
- ``GLOBAL_POSITION_INT``: the position (leaders: GNSS; the follower: its estimate, the
  midpoint of its model of the formation + R(psi_f_hat) q) as lat/lon by
  :mod:`medusa_onboard.common.geo`, never 0/0; vx/vy from the surge speed along the
  heading [cm/s]; hdg [cdeg]; ``alt`` (above mean sea level, the surface) and
  ``relative_alt`` [mm] both minus the depth, 0 without one (the leaders, or no reading);
- ``GPS_RAW_INT``: the leaders' fix (fix type 3D); the follower, which has no GNSS under
  water, fix type NO_GPS with its estimated position and its 1-sigma as ``h_acc`` [mm];
- ``VFR_HUD``: airspeed = speed through the water, groundspeed, heading [deg], throttle
  (mean thruster command [%, 0..100]), alt = minus the depth [m] (0 without one);
- ``SCALED_PRESSURE``: only with a depth reading: press_abs [hPa] of sea water at that
  depth (:mod:`.sea_pressure`), press_diff 0, temperature 0 (not measured);
- ``SYS_STATUS``: sensors (compass, gyro, water speed, motors; the leaders' GNSS) present,
  enabled and healthy while the vehicle link is up; battery unknown; ``drop_rate_comm`` =
  the acoustic failure rate [0.01 %] (follower: failed ranging exchanges; leaders: bad
  packets), ``errors_comm`` = acoustic errors;
- ``MISSION_CURRENT``: the next waypoint of the path mission (:mod:`.mission`), total,
  state (not started, active, paused, complete);
- ``NAMED_VALUE_FLOAT``: one per finite value given (names of at most 10 characters).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.common.geo import LocalFrame
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.gcs.sea_pressure import pressure_of_depth

NAME_LEN = 10  # NAMED_VALUE_FLOAT.name
_UINT32 = 0xFFFFFFFF

_S = mavlink
SENSORS_COMMON = (_S.MAV_SYS_STATUS_SENSOR_3D_MAG | _S.MAV_SYS_STATUS_SENSOR_3D_GYRO
                  | _S.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
                  | _S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
SENSORS_GNSS = _S.MAV_SYS_STATUS_SENSOR_GPS


@dataclass(frozen=True)
class StreamRates:
    """Rates [Hz of vehicle time] of the periodic messages; 0 switches one off."""

    attitude: float = 2.0
    position: float = 2.0  # GLOBAL_POSITION_INT
    gps_raw: float = 1.0
    vfr_hud: float = 2.0
    sys_status: float = 1.0
    mission_current: float = 1.0
    named_values: float = 2.0  # NAMED_VALUE_FLOAT
    pressure: float = 1.0  # SCALED_PRESSURE (only with a depth)


@dataclass(frozen=True)
class VehicleStatus:
    """What the telemetry says of the vehicle at vehicle time ``t`` [s]."""

    t: float
    heading: float  # [rad, NED]
    yaw_rate: float  # [rad/s]
    surge: float  # speed through the water [m/s]
    position: tuple[float, float] | None = None  # local NED [m]
    position_sd: float | None = None  # 1-sigma of an estimated position [m]; None = GNSS
    gnss: bool = False  # the vehicle navigates with GNSS (the leaders)
    throttle: float = 0.0  # mean thruster command [%]
    link_ok: bool = True  # the vehicle link (sensors, thrusters) is up
    comm_fail_rate: float | None = None  # acoustic failure rate [0..1]
    comm_errors: int = 0
    mission_seq: int = 0
    mission_total: int = 0
    mission_state: int = mavlink.MISSION_STATE_UNKNOWN
    values: Mapping[str, float] = field(default_factory=dict)
    depth: float | None = None  # [m, positive down] of the pressure sensor; None: none


def _int16(v: float) -> int:
    return max(-32767, min(32767, round(v)))


def _uint16(v: float) -> int:
    return max(0, min(65534, round(v)))


class StreamScheduler:
    """Which groups are due at vehicle time ``t``: each group's next time advances by its
    period past ``t`` (a long frame does not cause a burst of catch-up messages)."""

    def __init__(self, rates: StreamRates) -> None:
        self.periods = {k: 1.0 / v for k, v in rates.__dict__.items() if v > 0}
        self._next: dict[str, float] = {}

    def due(self, t: float) -> list[str]:
        out = []
        for k, period in self.periods.items():
            nxt = self._next.get(k)
            if nxt is not None and t < nxt - 1e-9:
                continue
            out.append(k)
            nxt = t if nxt is None else nxt
            while nxt <= t + 1e-9:
                nxt += period
            self._next[k] = nxt
        return out

    def any_due(self, t: float) -> bool:
        return any(t >= self._next.get(k, -math.inf) - 1e-9 for k in self.periods)


def stream_messages(mav: mavlink.MAVLink, st: VehicleStatus, groups: list[str],
                    frame: LocalFrame) -> list[mavlink.MAVLink_message]:
    """The messages of ``groups`` (names of :class:`StreamRates` fields) for ``st``.
    Raises ValueError for a value name longer than 10 characters."""
    ms = max(0, round(st.t * 1000.0)) & _UINT32
    psi = wrap_pi(st.heading)
    hdg_cdeg = round(math.degrees(psi) % 360.0 * 100.0) % 36000
    vx, vy = st.surge * math.cos(psi), st.surge * math.sin(psi)
    latlon = None
    if st.position is not None:
        latlon = frame.to_latlon_e7(*st.position)
        if latlon == (0, 0):
            latlon = None
    depth = st.depth if st.depth is not None and math.isfinite(st.depth) else None
    alt_mm = 0 if depth is None else max(-2**31, min(2**31 - 1, round(-1000.0 * depth)))
    out: list[mavlink.MAVLink_message] = []
    for g in groups:
        if g == "attitude":
            out.append(mav.attitude_encode(ms, 0.0, 0.0, psi, 0.0, 0.0, st.yaw_rate))
        elif g == "position" and latlon is not None:
            out.append(mav.global_position_int_encode(
                ms, latlon[0], latlon[1], alt_mm, alt_mm, _int16(100.0 * vx),
                _int16(100.0 * vy), 0, hdg_cdeg))
        elif g == "gps_raw":
            out.append(_gps_raw(mav, st, latlon, hdg_cdeg))
        elif g == "vfr_hud":
            out.append(mav.vfr_hud_encode(
                st.surge, abs(st.surge), round(math.degrees(psi) % 360.0) % 360,
                _uint16(max(0.0, min(100.0, st.throttle))), alt_mm / 1000.0, 0.0))
        elif g == "pressure" and depth is not None:
            out.append(mav.scaled_pressure_encode(ms, pressure_of_depth(depth), 0.0, 0))
        elif g == "sys_status":
            out.append(_sys_status(mav, st))
        elif g == "mission_current" and st.mission_total > 0:
            out.append(mav.mission_current_encode(st.mission_seq, st.mission_total,
                                                  st.mission_state))
        elif g == "named_values":
            for name, v in st.values.items():
                if len(name) > NAME_LEN:
                    raise ValueError(f"NAMED_VALUE_FLOAT name {name!r} is longer than 10 "
                                     "characters")
                if math.isfinite(v):
                    out.append(mav.named_value_float_encode(ms, name.encode(), float(v)))
    return out


def _gps_raw(mav: mavlink.MAVLink, st: VehicleStatus, latlon: tuple[int, int] | None,
             hdg_cdeg: int) -> mavlink.MAVLink_message:
    usec = max(0, round(st.t * 1e6))
    lat, lon = latlon if latlon is not None else (0, 0)
    vel = _uint16(100.0 * abs(st.surge))
    if st.gnss:
        fix = mavlink.GPS_FIX_TYPE_3D_FIX if latlon is not None else mavlink.GPS_FIX_TYPE_NO_FIX
        h_acc = 0
    else:  # the follower: no GNSS under water, the estimate and its uncertainty
        fix = mavlink.GPS_FIX_TYPE_NO_GPS
        sd = st.position_sd
        h_acc = 0 if sd is None or not math.isfinite(sd) else min(_UINT32, round(sd * 1000))
    return mav.gps_raw_int_encode(usec, fix, lat, lon, 0, 65535, 65535, vel, hdg_cdeg, 255,
                                  0, h_acc)


def _sys_status(mav: mavlink.MAVLink, st: VehicleStatus) -> mavlink.MAVLink_message:
    present = SENSORS_COMMON | (SENSORS_GNSS if st.gnss else 0)
    health = present if st.link_ok else 0
    if st.gnss and st.position is None:
        health &= ~SENSORS_GNSS
    rate = st.comm_fail_rate
    drop = 0 if rate is None or not math.isfinite(rate) else _uint16(10000.0 * rate)
    return mav.sys_status_encode(present, present, health, 0, 65535, -1, -1, min(drop, 10000),
                                 _uint16(st.comm_errors), 0, 0, 0, 0)
