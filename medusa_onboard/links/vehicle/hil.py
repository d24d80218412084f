"""SITL vehicle interface: PX4-style MAVLink HIL in lockstep with the world, UDP on loopback.

Protocol (one MAVLink 2 frame per datagram, both directions)
------------------------------------------------------------
Addressing: for vehicle ``sysid`` and a run's base port ``B`` (:func:`hil_ports`), the world
end binds 127.0.0.1:B + 10*sysid and the vehicle binds 127.0.0.1:B + 10*sysid + 1; each
sends only to the other. Offsets 2..9 of each 10-port block are free for other links.
The world sends as system :data:`WORLD_SYSID`; the vehicle as its own sysid, component 1.

World -> vehicle, stamped with simulated ``time_usec`` [us]:

- ``HIL_GPS`` (optional, before the HIL_SENSOR of the same step): lat/lon [1e-7 deg] from
  :mod:`medusa_onboard.common.geo` around the shared origin, vn/ve/vd [cm/s], cog [cdeg], eph,
  fix_type 3. A leader navigates on it; the follower only keeps it as ground truth.
- ``HIL_SENSOR``, one per lockstep step, with these fields (``fields_updated`` bits
  :data:`SENSOR_FIELDS`); the vehicle is level, roll = pitch = 0:

  - heading psi as a magnetic field in the body frame (x forward, y starboard, z down) of a
    declination-free Earth field whose horizontal part points north:
    xmag = H cos(psi), ymag = -H sin(psi), zmag = Z [gauss], H = :data:`MAG_H_GAUSS`,
    Z = :data:`MAG_Z_GAUSS`; decoded as psi = atan2(-ymag, xmag).
  - yaw rate r [rad/s] (positive clockwise seen from above) in zgyro.
  - surge speed through water u [m/s] (DVL / paddlewheel) as a signed dynamic pressure:
    diff_pressure [hPa] = 0.5 * rho * u * |u| / 100, rho = :data:`RHO_WATER` kg/m^3;
    decoded as u = sign(q) * sqrt(200 |q| / rho).

  - the follower's pressure depth in abs_pressure (:mod:`.hil_depth`, its bit when set).

  Values are float32 on the wire: heading and rates come back to about 1e-7 relative.

Vehicle -> world:

- ``HIL_ACTUATOR_CONTROLS`` answering each HIL_SENSOR: time_usec = the stamp answered,
  controls[0] = port, controls[1] = starboard thruster, controls[2] = vertical thrusters
  in [-1, 1] (= command / 100 %), controls[3..15] = 0; mode = MAV_MODE_FLAG_HIL_ENABLED |
  MAV_MODE_FLAG_AUTO_ENABLED, plus MAV_MODE_FLAG_SAFETY_ARMED after a command() and until
  a zero(); flags = HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP.
- ``HEARTBEAT`` once per simulated second (type MAV_TYPE_SUBMARINE for a follower,
  MAV_TYPE_SURFACE_BOAT for a leader: by role, not id; autopilot MAV_AUTOPILOT_GENERIC,
  base_mode as mode above, system_status ACTIVE when armed, else STANDBY).

Lockstep: the world sends a step's sensors and waits for the answer before stepping physics.
:meth:`HilVehicle.samples` advances the :class:`~medusa_onboard.common.clock.LockstepClock` to
time_usec / 1e6 exactly when it hands the sample over, so the consumer sees the sample
before any task sleeping on the clock wakes for that time. The daemon must answer every
sample with :meth:`HilVehicle.command` (or :meth:`HilVehicle.zero`). A HIL_SENSOR repeated
with the stamp already answered (the world retrying) gets the same answer again; an older
stamp is dropped as stale, except a *clock step back* (a resync; SITL's ``clock_jump``): a
stamp :data:`STEP_BACK_MIN` or more behind the last one in a frame that follows the world's
previous one (the next MAVLink ``seq``) is taken, the clock steps back with it
(:meth:`LockstepClock.step_back`), counted (``clock_steps``) and logged once. A datagram
the network repeats or delays is no step: its seq is an old one (signed, a replay). In a
SITL run (:mod:`medusa_onboard.links.run_token`) every frame is signed both ways with the
run's key and one that is not is refused (``refused``): a process that took the other end's
port cannot drive or feed the vehicle. Both ends' sockets are connected to each other: the
kernel drops datagrams from any other address before they are queued (a flood from another
local process cannot end the run, issue 16); frames from another system and malformed
frames are counted and dropped; nothing a datagram holds can raise.
"""

from __future__ import annotations

import asyncio
import ipaddress
import logging
import math
from collections.abc import AsyncIterator
from dataclasses import asdict, dataclass

from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.common.clock import LockstepClock
from medusa_onboard.common.geo import GeoOrigin
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.run_token import hil_auth
from medusa_onboard.links.vehicle.base import MavParser, VehicleInterface, mav_type, pack
from medusa_onboard.links.vehicle.config import (  # noqa: F401 (the HIL protocol's ports)
    HIL_VEHICLE_OFFSET,
    HIL_WORLD_OFFSET,
    PORT_STRIDE,
    HilConfig,
    hil_ports,
)
from medusa_onboard.links.vehicle.hil_depth import VERT, decode_depth, depth_valid
from medusa_onboard.links.vehicle.pressure import RHO_SEA as RHO_WATER  # of the STW encoding
from medusa_onboard.roles.core_io import NavSample

WORLD_SYSID = 250
"""MAVLink system id the SITL world sends as (not a vehicle, not a GCS)."""
WORLD_COMPID = 1
MAG_H_GAUSS = 0.27
"""Horizontal (north) component of the simulated magnetic field [gauss]."""
MAG_Z_GAUSS = 0.35
"""Vertical (down) component of the simulated magnetic field [gauss]."""

SENSOR_FIELDS = (
    mavlink.HIL_SENSOR_UPDATED_ZGYRO
    | mavlink.HIL_SENSOR_UPDATED_XMAG
    | mavlink.HIL_SENSOR_UPDATED_YMAG
    | mavlink.HIL_SENSOR_UPDATED_ZMAG
    | mavlink.HIL_SENSOR_UPDATED_DIFF_PRESSURE
)
"""``fields_updated`` bits a HIL_SENSOR must carry."""

STEP_BACK_MIN = 1.0
"""A sensor stamp this far [s] (ten frames at 10 Hz) or more behind the last one, in
sequence, is a step back of the vehicle clock; less, a stale frame."""
log = logging.getLogger(__name__)

MODE_BASE = mavlink.MAV_MODE_FLAG_HIL_ENABLED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
N_CONTROLS = 16


def heading_to_mag(psi: float) -> tuple[float, float, float]:
    """Heading psi [rad, NED] -> body-frame magnetic field (xmag, ymag, zmag) [gauss]."""
    return MAG_H_GAUSS * math.cos(psi), -MAG_H_GAUSS * math.sin(psi), MAG_Z_GAUSS


def mag_to_heading(xmag: float, ymag: float) -> float:
    """Body-frame horizontal field [gauss] -> heading [rad, NED] in [-pi, pi)."""
    return wrap_pi(math.atan2(-ymag, xmag))


def surge_to_pressure(u: float) -> float:
    """Surge speed through water u [m/s] -> signed dynamic pressure [hPa]."""
    return 0.5 * RHO_WATER * u * abs(u) / 100.0


def pressure_to_surge(q: float) -> float:
    """Signed dynamic pressure [hPa] -> surge speed through water [m/s]."""
    return math.copysign(math.sqrt(200.0 * abs(q) / RHO_WATER), q)


def check_loopback(host: str) -> str:
    """Return ``host`` if it is a loopback IP address, else raise ValueError."""
    try:
        ok = ipaddress.ip_address(host).is_loopback
    except ValueError:
        ok = False
    if not ok:
        raise ValueError(f"HIL links are loopback only, got host {host!r}")
    return host


@dataclass
class HilCounters:
    """HIL-specific counters."""

    answered: int = 0  # sensor frames answered (first answer per stamp)
    missed: int = 0  # sensor frames superseded before they were answered
    repeats: int = 0  # sensor frames repeated with an answered stamp (answer re-sent)
    stale: int = 0  # sensor frames older than the last one, dropped
    clock_steps: int = 0  # steps back of the vehicle clock taken (module docstring)
    heartbeats: int = 0  # HEARTBEATs sent
    send_errors: int = 0  # socket errors reported by the OS
    refused: int = 0  # frames not signed by this run's world (a SITL run's token)


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, owner: HilVehicle) -> None:
        self.owner = owner

    def datagram_received(self, data: bytes, addr: tuple) -> None:
        self.owner._on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:
        self.owner.hil.send_errors += 1


class HilVehicle(VehicleInterface):
    """The vehicle end of the HIL link (see the module docstring for the protocol).

    ``world_addr`` is the world's (host, port), ``local_port`` the port this end binds on
    127.0.0.1; use :meth:`from_config` to derive both from the run's base port.
    """

    def __init__(
        self,
        clock: LockstepClock,
        sysid: int,
        world_addr: tuple[str, int],
        local_port: int,
        origin: GeoOrigin | None = None,
        cfg: HilConfig | None = None,
        *,
        role: str,
    ) -> None:
        cfg = cfg if cfg is not None else HilConfig()
        super().__init__(sysid, origin, cfg.gnss_timeout, role)
        self.cfg = cfg
        self.clock = clock
        self.world_addr = (check_loopback(world_addr[0]), int(world_addr[1]))
        self.local_port = local_port
        self.hil = HilCounters()
        self._mav = mavlink.MAVLink(None, sysid, 1)
        self._parser = MavParser()
        self._transport: asyncio.DatagramTransport | None = None
        self._queue: asyncio.Queue[NavSample | None] = asyncio.Queue()
        self._last_stamp: int | None = None  # time_usec of the latest sensor frame
        self._world_seq: int | None = None  # MAVLink seq of the world's latest frame
        self.last_clock_step: float | None = None  # the latest step back [s], negative
        self._pending = False  # the latest sensor frame is not answered yet
        self._last_answer: mavlink.MAVLink_message | None = None  # re-packed on a repeat
        self._last_answer_stamp: int | None = None
        self._armed = False
        self._next_heartbeat: float | None = None
        self._last_command_t: float | None = None
        self._closed = False
        self._auth = hil_auth(self._mav, sysid)  # in a SITL run: signed both ways

    @classmethod
    def from_config(
        cls, cfg: HilConfig, clock: LockstepClock, sysid: int, origin: GeoOrigin | None = None,
        *, role: str,
    ) -> HilVehicle:
        world_port, vehicle_port = hil_ports(cfg.base_port, sysid)
        return cls(clock, sysid, ("127.0.0.1", world_port), vehicle_port, origin, cfg,
                   role=role)

    # ------------------------------------------------------------------ lifecycle
    async def open(self) -> None:
        if self._transport is not None:
            return
        loop = asyncio.get_running_loop()
        # connected to the world: the kernel queues only the world's datagrams, so a flood
        # from another local socket can neither fill our buffer nor crowd out HIL_SENSOR
        transport, _ = await loop.create_datagram_endpoint(
            lambda: _Protocol(self), local_addr=("127.0.0.1", self.local_port),
            remote_addr=self.world_addr,
        )
        self._transport = transport
        self._closed = False

    async def close(self) -> None:
        if self._transport is None or self._closed:
            return
        await self.zero()
        self._closed = True
        self._transport.close()
        self._transport = None
        self._queue.put_nowait(None)

    async def samples(self) -> AsyncIterator[NavSample]:
        while True:
            s = await self._queue.get()
            if s is None:
                return
            if s.t > self.clock.now():
                self.clock.advance(s.t)
            elif s.t < self.clock.now():  # a step back, taken in _on_sensor
                self.clock.step_back(s.t)
            self._heartbeat_due(s.t)
            self.counters.samples += 1
            yield s

    # ------------------------------------------------------------------ commands
    async def command(self, t: float, cmd_port: float, cmd_stbd: float,
                      cmd_vert: float = 0.0) -> None:
        """Answer the latest sensor frame with these thruster commands [%].

        ``t`` is the vehicle time the commands were computed for (normally the sample's t);
        the answer carries the stamp of the latest sensor frame, which is what the world
        waits for. A command with no frame received yet is stamped 0.
        """
        self._armed = True
        self._last_command_t = t
        self._answer(self._thrust_fraction(cmd_port), self._thrust_fraction(cmd_stbd),
                     self._thrust_fraction(cmd_vert))

    async def zero(self) -> None:
        """Answer / send zero thrust now, disarmed (mode without SAFETY_ARMED)."""
        self._armed = False
        self._answer(0.0, 0.0)

    def _answer(self, port: float, stbd: float, vert: float = 0.0) -> None:
        stamp = self._last_stamp if self._last_stamp is not None else 0
        controls = [0.0] * N_CONTROLS
        controls[0], controls[1], controls[VERT] = port, stbd, vert
        mode = MODE_BASE | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self._armed else 0)
        msg = self._mav.hil_actuator_controls_encode(
            stamp, controls, mode, mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP)
        frame = pack(self._mav, msg)
        if not self._send(frame):
            return
        self.counters.commands += 1
        self._last_answer, self._last_answer_stamp = msg, stamp
        if self._pending:
            self._pending = False
            self.hil.answered += 1

    def _send(self, frame: bytes) -> bool:
        if self._transport is None or self._transport.is_closing():
            self.counters.dropped += 1
            return False
        self._transport.sendto(frame)  # connected: to the world
        return True

    def _heartbeat_due(self, t: float) -> None:
        if self._next_heartbeat is not None and t < self._next_heartbeat:
            return
        period = self.cfg.heartbeat_period
        if self._next_heartbeat is None:
            self._next_heartbeat = t
        while self._next_heartbeat <= t:
            self._next_heartbeat += period
        mode = MODE_BASE | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self._armed else 0)
        status = mavlink.MAV_STATE_ACTIVE if self._armed else mavlink.MAV_STATE_STANDBY
        msg = self._mav.heartbeat_encode(
            mav_type(self.role), mavlink.MAV_AUTOPILOT_GENERIC, mode, 0, status
        )
        if self._send(pack(self._mav, msg)):
            self.hil.heartbeats += 1

    # ------------------------------------------------------------------ reception
    def _on_datagram(self, data: bytes, addr: tuple) -> None:
        if self._closed:
            return
        if (addr[0], addr[1]) != self.world_addr:
            self.counters.foreign += 1
            return
        msgs, malformed = self._parser.parse_datagram(data)
        if malformed:
            self.counters.malformed += 1
        chained = True  # each frame of this datagram so far followed the one before it
        for m in msgs:
            if m.get_srcSystem() != WORLD_SYSID:
                self.counters.foreign += 1
                continue
            if self._auth is not None:
                if not self._auth.ok(m):
                    self.hil.refused += 1
                    continue
                self._auth.fresh()
            prev, seq = self._world_seq, m.get_seq()
            mid, self._world_seq = m.get_msgId(), seq
            # in sequence: from the world's previous frame on, every seq the next one (a
            # repeated HIL_GPS + HIL_SENSOR datagram is not, though its two frames are)
            chained = chained and prev is not None and seq == (prev + 1) & 0xFF
            if mid == mavlink.MAVLINK_MSG_ID_HIL_SENSOR:
                self._on_sensor(m, chained)
            elif mid == mavlink.MAVLINK_MSG_ID_HIL_GPS:
                self._on_gps(m)
            else:
                self.counters.foreign += 1

    def _on_gps(self, m: mavlink.MAVLink_hil_gps_message) -> None:
        if m.fix_type < mavlink.GPS_FIX_TYPE_3D_FIX or not (
            -900_000_000 <= m.lat <= 900_000_000 and -1_800_000_000 <= m.lon <= 1_800_000_000
        ):
            self.counters.malformed += 1
            return
        self._on_fix(m.time_usec / 1e6, m.lat * 1e-7, m.lon * 1e-7)

    def _on_sensor(self, m: mavlink.MAVLink_hil_sensor_message, in_sequence: bool) -> None:
        """A HIL_SENSOR; ``in_sequence``: it follows the world's previous frame (its seq)."""
        stamp, last = m.time_usec, self._last_stamp
        step = last is not None and last - stamp >= STEP_BACK_MIN * 1e6 and in_sequence
        if last is not None and stamp <= last and not step:
            if stamp == last and stamp == self._last_answer_stamp:
                self.hil.repeats += 1
                if self._last_answer is not None:  # packed again: a new signature
                    self._send(pack(self._mav, self._last_answer))
            else:
                self.hil.stale += 1
            return
        values = (m.zgyro, m.xmag, m.ymag, m.diff_pressure)
        if (
            m.fields_updated & SENSOR_FIELDS != SENSOR_FIELDS
            or not all(math.isfinite(v) for v in values)
            or m.xmag == 0.0 == m.ymag
            or not depth_valid(m)
        ):
            self.counters.malformed += 1
            return
        if self._pending:
            self.hil.missed += 1
        t = stamp / 1e6
        x, y = self._nav_position(t)
        sample = NavSample(t=t, heading=mag_to_heading(m.xmag, m.ymag), yaw_rate=float(m.zgyro),
                           surge=pressure_to_surge(m.diff_pressure), x=x, y=y,
                           depth=decode_depth(m))
        if step:
            self._stepped_back(last, stamp)
        self._last_stamp = stamp
        self._pending = True
        if self._queue.qsize() >= self.cfg.queue_size:
            self._queue.get_nowait()
            self.counters.overruns += 1
        self._queue.put_nowait(sample)

    def _stepped_back(self, last: int, stamp: int) -> None:
        """Count and log a step back of the vehicle clock from ``last`` to ``stamp`` [us]."""
        self.hil.clock_steps += 1
        self.last_clock_step = (stamp - last) / 1e6
        self._next_heartbeat = None  # the heartbeat period goes on from the new time
        log.warning("HIL link %d: vehicle clock stepped back %+.3f s (%.3f s to %.3f s)",
                    self.sysid, self.last_clock_step, last / 1e6, stamp / 1e6, extra={
                        "event": "clock_step", "step": self.last_clock_step, "t": stamp / 1e6})

    def report(self) -> dict:
        rep = self._base_report()
        rep.update(kind="hil", link_up=self._transport is not None and self._last_stamp is not None)
        rep.update(asdict(self.hil))
        rep["t_last"] = self._last_stamp / 1e6 if self._last_stamp is not None else None
        rep["pending"] = self._pending
        rep["last_clock_step"] = self.last_clock_step
        rep["t_command"] = self._last_command_t
        return rep
