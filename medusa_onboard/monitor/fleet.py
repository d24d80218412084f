"""The ground station's picture of the fleet, built from MAVLink messages alone (no I/O).

:meth:`FleetModel.update` takes one decoded message and the time it was received [s, any
clock: the wall clock live, the log's stamps in a replay] and keeps, per vehicle (a system
id whose component 1 sent a HEARTBEAT that is not a ground station's):

- type and role (MAV_TYPE_SUBMARINE: a follower; MAV_TYPE_SURFACE_BOAT: a leader, whatever
  the system id; any number of followers), mode
  (HEARTBEAT custom_mode named from the dialect's MEDUSA_FOLLOWER_MODE / MEDUSA_LEADER_MODE,
  so a mode the dialect gains is named without changing this file), armed, system status;
- position (GLOBAL_POSITION_INT, as lat/lon and local NED metres around the mission origin
  by :mod:`medusa_onboard.common.geo`), heading [rad, NED, clockwise from north] (the latest
  of ATTITUDE.yaw, GLOBAL_POSITION_INT.hdg, VFR_HUD.heading), speed over ground [m/s]
  (VFR_HUD.groundspeed, else GLOBAL_POSITION_INT's vx, vy);
- link quality: SYS_STATUS.drop_rate_comm (the acoustic link's failure rate, 0.01 % units)
  and the rate of messages received over the last :attr:`Thresholds.rate_window` s;
- every NAMED_VALUE_FLOAT's latest value, MISSION_CURRENT's seq, last heard;
- depth (:mod:`medusa_onboard.monitor.depth`): its own (SCALED_PRESSURE), and on a leader
  what it relays of each follower (:mod:`medusa_onboard.monitor.relay`: mode, last heard,
  depth); :meth:`FleetModel.depth_of` gives the newest for a vehicle (a follower's: its
  own or relayed by a leader).

:meth:`FleetModel.formation` derives the formation panel of one follower (Contract 3 of
issue 10; :meth:`FleetModel.formations`: one per follower, by id, the followers heard and
those the leaders relay): its eps_hat, delta_hat [m], range success rate rng_ok / (rng_ok
+ rng_tout), pos_sd [m], the covariance and the last range measured to each leader
(:mod:`~medusa_onboard.monitor.measured`), its mode as the leaders relay it (the newest
heard), its depth (own or relayed, the newest; and the newest relayed), and its position
reconstructed on the leaders' GNSS fixes: the midpoint of the two leaders' latest
positions + R(psi_f_hat) (q_x, q_y), q in the formation frame (x along psi_f_hat, y to
starboard).
:meth:`FleetModel.alerts` lists what needs the operator's eye at a given time: a vehicle
not heard for :attr:`Thresholds.stale_after` s, a follower with no new range for
:attr:`Thresholds.ranges_stale_after` s, a vehicle in mode ``lost`` or ``abort``.
STATUSTEXT and COMMAND_ACK go to :attr:`FleetModel.log`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from medusa_onboard.common.geo import LocalFrame
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.monitor.depth import DepthReading, from_pressure, newest
from medusa_onboard.monitor.frame import to_ned
from medusa_onboard.monitor.measured import MeasuredRange, MeasuredRanges, covariance
from medusa_onboard.monitor.names import FOLLOWER, LEADER, enum_name, mode_name, text_field
from medusa_onboard.monitor.relay import LeaderRelay, Relayed

ALERT_MODES = frozenset({"lost", "abort"})
"""Modes that raise an alert (either role)."""
UNKNOWN_DROP = 0xFFFF
"""SYS_STATUS.drop_rate_comm when not known (above 10000 = 100 % is not a rate)."""


@dataclass(frozen=True)
class Thresholds:
    """When the monitor raises an alert, and how it measures message rates [s]."""

    stale_after: float = 5.0  # a vehicle not heard for this long
    ranges_stale_after: float = 30.0  # the follower's rng_ok not growing for this long
    rate_window: float = 5.0  # message rate measured over this window


@dataclass
class VehicleState:
    """What the ground station knows of one vehicle (see the module docstring)."""

    sysid: int
    mav_type: int
    first_heard: float
    last_heard: float
    custom_mode: int | None = None
    armed: bool = False
    system_status: int = 0
    lat: float | None = None  # [deg]
    lon: float | None = None  # [deg]
    x: float | None = None  # [m, north of the origin]
    y: float | None = None  # [m, east of the origin]
    heading: float | None = None  # [rad, NED, clockwise from north]
    speed: float | None = None  # over ground [m/s]
    speed_from_hud: bool = False  # VFR_HUD heard: its groundspeed is the speed
    drop_rate: float | None = None  # acoustic failure rate [0..1] (SYS_STATUS)
    mission_seq: int | None = None
    values: dict[str, float] = field(default_factory=dict)  # NAMED_VALUE_FLOAT, latest
    depth: DepthReading | None = None  # its own (SCALED_PRESSURE)
    relay: LeaderRelay = field(default_factory=LeaderRelay)  # a leader's: the followers'
    measured: MeasuredRanges = field(default_factory=MeasuredRanges)  # a follower's ranges
    vehicle_t: float | None = None  # [s] its time_boot_ms of the latest NAMED_VALUE_FLOAT
    messages: int = 0
    trust: str = "-"  # the telemetry gate's mark: signed, unsigned, +addr (monitor.trust)
    _stamps: deque[float] = field(default_factory=deque, repr=False)

    @property
    def role(self) -> str:
        return FOLLOWER if self.mav_type == mavlink.MAV_TYPE_SUBMARINE else LEADER

    @property
    def mode(self) -> str:
        return mode_name(self.role, self.custom_mode)

    def rate(self, now: float, window: float) -> float:
        """Messages received per second over the last ``window`` s before ``now`` (over the
        time since first heard while that is shorter)."""
        st = self._stamps
        while st and st[0] < now - window:
            st.popleft()
        span = min(window, max(now - self.first_heard, 1.0))
        return len(st) / span


@dataclass(frozen=True)
class LogEntry:
    """One line of the log panel: a STATUSTEXT or a COMMAND_ACK (``kind``)."""

    t: float
    sysid: int
    kind: str  # "status" | "ack"
    severity: int  # MAV_SEVERITY (acks: INFO when accepted, WARNING otherwise)
    text: str


@dataclass(frozen=True)
class Ack:
    """A COMMAND_ACK received: ``command`` (MAV_CMD id) answered ``result`` (MAV_RESULT)."""

    t: float
    sysid: int
    command: int
    result: int

    @property
    def result_name(self) -> str:
        return enum_name("MAV_RESULT", self.result, "MAV_RESULT_")


@dataclass(frozen=True)
class Formation:
    """The formation panel (see the module docstring); None where not known."""

    follower: int | None
    leaders: tuple[int, ...]
    eps: float | None  # eps_hat [m]
    delta: float | None  # delta_hat [m]
    range_success: float | None  # rng_ok / (rng_ok + rng_tout) [0..1]
    ranges_ok: int | None
    ranges_timeout: int | None
    pos_sd: float | None  # [m]
    relayed_mode: str | None  # the follower's mode as the leaders last heard it
    reconstructed: tuple[float, float] | None  # follower (x north, y east) [m]
    depth: DepthReading | None = None  # the follower's, own or relayed (the newest)
    relayed_depth: DepthReading | None = None  # the newest a leader relayed
    pos_cov: tuple[float, float, float] | None = None  # (sxx, sxy, syy) [m^2] formation frame
    measured: tuple[MeasuredRange, ...] = ()  # the last range measured to each leader


@dataclass(frozen=True)
class Alert:
    sysid: int | None
    kind: str  # "stale" | "ranges" | "mode"
    text: str


class FleetModel:
    """Vehicles, formation, alerts and log from MAVLink messages (see the module docstring).

    ``frame``: the local frame of positions (default: the mission origin of
    :class:`~medusa_onboard.common.geo.GeoOrigin`). ``log_size``: lines kept.
    """

    def __init__(self, thresholds: Thresholds | None = None, frame: LocalFrame | None = None,
                 log_size: int = 500) -> None:
        self.thresholds = thresholds or Thresholds()
        self.frame = frame or LocalFrame()
        self.vehicles: dict[int, VehicleState] = {}
        self.log: deque[LogEntry] = deque(maxlen=log_size)
        self.log_count = 0  # entries ever appended to the log (the view's cursor)
        self.acks: deque[Ack] = deque(maxlen=log_size)
        self.ground_stations: set[int] = set()
        self.messages = 0  # every message given to update
        self.ignored = 0  # from ground stations, or before the sender's first HEARTBEAT
        self.now = -math.inf  # latest receive time seen
        self._ranges_grew: dict[int, float] = {}  # follower -> time rng_ok last grew (or appeared)
        self._rng_ok: dict[int, float] = {}

    # ------------------------------------------------------------------ input
    def update(self, msg: mavlink.MAVLink_message, t: float,
               trust: str | None = None) -> VehicleState | None:
        """Take one message received at ``t`` [s] (``trust``: the telemetry gate's mark of
        its sender, kept on the vehicle); returns the sender's state, or None when the
        message is not a vehicle's (a ground station's, or before its HEARTBEAT)."""
        self.messages += 1
        self.now = max(self.now, t)
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        mtype = msg.get_type()
        if mtype == "HEARTBEAT" and msg.type == mavlink.MAV_TYPE_GCS:
            self.ground_stations.add(sysid)
        v = self.vehicles.get(sysid)
        if v is None:
            if (mtype != "HEARTBEAT" or compid != 1 or sysid == 0
                    or sysid in self.ground_stations):
                self.ignored += 1
                return None
            v = self.vehicles[sysid] = VehicleState(sysid, msg.type, t, t)
        v.last_heard = max(v.last_heard, t)
        v.messages += 1
        if trust is not None:
            v.trust = trust
        v._stamps.append(t)
        handler = _HANDLERS.get(mtype)
        if handler is not None:
            handler(self, v, msg, t)
        return v

    def _heartbeat(self, v: VehicleState, m, t: float) -> None:
        if m.get_srcComponent() != 1:
            return
        v.mav_type = m.type
        v.system_status = m.system_status
        v.armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        custom = bool(m.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        v.custom_mode = m.custom_mode if custom else None

    def _global_position(self, v: VehicleState, m, t: float) -> None:
        if m.lat == 0 and m.lon == 0:  # "no position" by MAVLink custom
            return
        v.lat, v.lon = m.lat * 1e-7, m.lon * 1e-7
        v.x, v.y = self.frame.from_latlon_e7(m.lat, m.lon)
        if m.hdg != 0xFFFF:
            v.heading = math.radians(m.hdg / 100.0)
        if not v.speed_from_hud:
            v.speed = math.hypot(m.vx, m.vy) / 100.0

    def _vfr_hud(self, v: VehicleState, m, t: float) -> None:
        v.speed_from_hud = True
        v.speed = float(m.groundspeed)
        v.heading = math.radians(m.heading % 360)

    def _attitude(self, v: VehicleState, m, t: float) -> None:
        v.heading = float(m.yaw) % (2.0 * math.pi)

    def _sys_status(self, v: VehicleState, m, t: float) -> None:
        drop = m.drop_rate_comm
        v.drop_rate = drop / 10000.0 if 0 <= drop <= 10000 else None

    def _mission_current(self, v: VehicleState, m, t: float) -> None:
        v.mission_seq = m.seq

    def _named_value(self, v: VehicleState, m, t: float) -> None:
        name = text_field(m.name)
        v.values[name] = float(m.value)
        if v.role == FOLLOWER:
            v.vehicle_t = m.time_boot_ms * 1e-3
            v.measured.on_value(name, float(m.value))
            if name == "rng_ok":
                last = self._rng_ok.get(v.sysid)
                if last is None or m.value > last:
                    self._ranges_grew[v.sysid] = t
                self._rng_ok[v.sysid] = float(m.value)
        elif v.role == LEADER:
            v.relay.on_value(name, float(m.value), m.time_boot_ms, t, v.sysid)

    def _scaled_pressure(self, v: VehicleState, m, t: float) -> None:
        v.depth = from_pressure(float(m.press_abs), t, v.sysid) or v.depth

    def _statustext(self, v: VehicleState, m, t: float) -> None:
        self._append(LogEntry(t, v.sysid, "status", m.severity, text_field(m.text)))

    def _command_ack(self, v: VehicleState, m, t: float) -> None:
        ack = Ack(t, v.sysid, m.command, m.result)
        self.acks.append(ack)
        ok = m.result == mavlink.MAV_RESULT_ACCEPTED
        self._append(LogEntry(
            t, v.sysid, "ack", mavlink.MAV_SEVERITY_INFO if ok else mavlink.MAV_SEVERITY_WARNING,
            f"{enum_name('MAV_CMD', m.command, 'MAV_CMD_')}: {ack.result_name}"))

    def _append(self, entry: LogEntry) -> None:
        self.log.append(entry)
        self.log_count += 1

    # ------------------------------------------------------------------ views
    def follower(self) -> VehicleState | None:
        """The first follower (the lowest system id of type submarine), if heard."""
        subs = [v for v in self.vehicles.values() if v.role == FOLLOWER]
        return min(subs, key=lambda v: v.sysid) if subs else None

    def follower_ids(self) -> list[int]:
        """Every follower known, by id: those heard (submarines) and those the leaders
        relay under their own names (heard only acoustically, by the leaders)."""
        ids = {v.sysid for v in self.vehicles.values() if v.role == FOLLOWER}
        for ld in self.leaders():
            ids.update(ld.relay.keyed)
        return sorted(ids)

    def leaders(self) -> list[VehicleState]:
        """The leaders heard, by system id."""
        return sorted((v for v in self.vehicles.values() if v.role == LEADER),
                      key=lambda v: v.sysid)

    def relayed(self, follower: int | None) -> list[tuple[int, Relayed]]:
        """(leader id, what it relays) of ``follower`` for every leader that relays it
        (None: the unkeyed names of a monitor that knows no follower yet)."""
        first = self.follower()
        only = first.sysid if first is not None else None
        out = []
        for ld in self.leaders():
            r = ld.relay.of(follower, only)
            if r is not None:
                out.append((ld.sysid, r))
        return out

    def formations(self) -> list[Formation]:
        """The formation panel of every follower (:meth:`follower_ids`), or of the unknown
        one when none is known."""
        return [self.formation(i) for i in self.follower_ids()] or [self.formation()]

    def formation(self, follower: int | None = None) -> Formation:
        """The formation panel of ``follower`` (default: the first of :meth:`follower_ids`)."""
        if follower is None:
            ids = self.follower_ids()
            follower = ids[0] if ids else None
        f = self.vehicles.get(follower) if follower is not None else None
        leaders = self.leaders()
        vals = f.values if f is not None else {}
        ok, tout = vals.get("rng_ok"), vals.get("rng_tout")
        success = ok / (ok + tout) if ok is not None and tout is not None and ok + tout > 0 \
            else None
        relays = self.relayed(follower)
        heard = [(r.heard if r.heard is not None else -math.inf, r.mode) for _, r in relays
                 if r.mode]
        relayed_mode = mode_name(FOLLOWER, max(heard)[1]) if heard else None
        relayed_depth = newest(r.depth for _, r in relays)
        return Formation(
            follower=follower,
            leaders=tuple(ld.sysid for ld in leaders),
            eps=vals.get("eps_hat"), delta=vals.get("delta_hat"),
            range_success=success,
            ranges_ok=int(ok) if ok is not None else None,
            ranges_timeout=int(tout) if tout is not None else None,
            pos_sd=vals.get("pos_sd"), relayed_mode=relayed_mode,
            reconstructed=self.reconstructed(follower),
            depth=newest([f.depth if f is not None else None, relayed_depth]),
            relayed_depth=relayed_depth, pos_cov=covariance(vals),
            measured=tuple(f.measured.ranges(f.vehicle_t)) if f is not None else (),
        )

    def depth_of(self, v: VehicleState) -> DepthReading | None:
        """The newest depth of ``v``: a follower's own or relayed by a leader, another
        vehicle's own."""
        if v.role != FOLLOWER:
            return v.depth
        return newest([v.depth, *(r.depth for _, r in self.relayed(v.sysid))])

    def reconstructed(self, follower: int | None = None) -> tuple[float, float] | None:
        """A follower's (default: the first's) (x north, y east) [m] on the leaders' latest
        fixes: their midpoint + R(psi_f_hat) (q_x, q_y); None until the two leaders'
        positions and the follower's q_x, q_y and psi_f_hat are all known."""
        f = self.follower() if follower is None else self.vehicles.get(follower)
        pos = [(ld.x, ld.y) for ld in self.leaders() if ld.x is not None and ld.y is not None]
        if f is None or len(pos) < 2:
            return None
        try:
            qx, qy, psi = f.values["q_x"], f.values["q_y"], f.values["psi_f_hat"]
        except KeyError:
            return None
        (x2, y2), (x3, y3) = pos[:2]
        return to_ned((0.5 * (x2 + x3), 0.5 * (y2 + y3)), psi, (qx, qy))

    def alerts(self, now: float | None = None) -> list[Alert]:
        """What needs the operator's eye at ``now`` (default: the latest receive time)."""
        now = self.now if now is None else now
        th = self.thresholds
        out: list[Alert] = []
        for v in sorted(self.vehicles.values(), key=lambda v: v.sysid):
            silent = now - v.last_heard
            if silent > th.stale_after:
                out.append(Alert(v.sysid, "stale", f"{v.role} {v.sysid} not heard for "
                                                   f"{silent:.0f} s"))
            if v.mode in ALERT_MODES:
                out.append(Alert(v.sysid, "mode", f"{v.role} {v.sysid} in mode {v.mode}"))
        for f in sorted(self.vehicles.values(), key=lambda v: v.sysid):
            if f.role != FOLLOWER or now - f.first_heard <= th.ranges_stale_after:
                continue
            since = self._ranges_grew.get(f.sysid, f.first_heard)
            if now - since > th.ranges_stale_after:
                what = "no new range" if self._rng_ok.get(f.sysid) else "no range yet"
                who = "" if len(self.follower_ids()) == 1 else f"follower {f.sysid}: "
                out.append(Alert(f.sysid, "ranges", f"{who}{what} for {now - since:.0f} s"))
        return out


_HANDLERS = {
    "HEARTBEAT": FleetModel._heartbeat,
    "GLOBAL_POSITION_INT": FleetModel._global_position,
    "VFR_HUD": FleetModel._vfr_hud,
    "ATTITUDE": FleetModel._attitude,
    "SYS_STATUS": FleetModel._sys_status,
    "MISSION_CURRENT": FleetModel._mission_current,
    "NAMED_VALUE_FLOAT": FleetModel._named_value,
    "SCALED_PRESSURE": FleetModel._scaled_pressure,
    "STATUSTEXT": FleetModel._statustext,
    "COMMAND_ACK": FleetModel._command_ack,
}
"""Message type -> FleetModel method (the others only mark the sender heard)."""

