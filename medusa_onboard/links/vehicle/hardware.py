"""Hardware vehicle interface: MAVLink 2 over a serial port to the low-level controller (LLC).

Messages read (from system ``target_system``; any component unless stated):

- ``ATTITUDE``: yaw [rad] is the NED heading (0 = north, clockwise) and yawspeed [rad/s]
  the yaw rate. **Each ATTITUDE produces one NavSample**, stamped on arrival with the
  vehicle clock (a :class:`~medusa_onboard.common.clock.MonotonicClock` by default), combining
  the latest of the values below.
- ``SCALED_IMU``: zgyro [mrad/s] -> yaw rate, used when ATTITUDE.yawspeed is not finite, or
  always with ``yaw_rate_source = "scaled_imu"``.
- speed through water: ``NAMED_VALUE_FLOAT`` named ``stw_name`` (default "STW") [m/s, signed
  surge], the default because no standard MAVLink field means "speed through water"; or
  ``VFR_HUD.airspeed`` [m/s] with ``stw_source = "vfr_hud"`` (unsigned: no astern speed).
- position: ``GLOBAL_POSITION_INT`` lat/lon [1e-7 deg] (0/0 means no position), or
  ``GPS_RAW_INT`` (only with fix_type >= 3D) with ``position_source = "gps_raw_int"``;
  converted to local NED by :mod:`medusa_onboard.common.geo`. Leaders navigate on it; the
  follower keeps it as ground truth only (see :mod:`.base`).
- depth: ``SCALED_PRESSURE2.press_abs`` or ``SCALED_PRESSURE.press_abs`` [hPa]
  (``pressure_source``, :mod:`.hardware_depth`) -> NavSample.depth.
- ``HEARTBEAT`` from (``target_system``, ``target_component``): the link watchdog.
- the common clock of the leaders' coordination (``time_source``), GNSS time as UTC
  [us since the Unix epoch]: ``SYSTEM_TIME.time_unix_usec`` (the default: the MAVLink field
  for UTC, which ArduPilot and PX4 fill from their GNSS once it has time; 0 = unknown), or
  ``GPS_RAW_INT.time_usec`` with ``time_source = "gps_raw_int"`` (only with fix_type >= 2D:
  the spec allows time since boot there, which ArduPilot and PX4 send, so it is taken only
  from an LLC known to put UTC in it). A time outside 2020-01-01 .. 2100-01-01 is not a
  UTC and is counted (``no_time``). Each one sets ``common_offset`` = UTC - vehicle time of
  arrival [s] (the serial link's few ms of latency are its error: millimetres along the
  path at 0.5 m/s); the offset is held between messages and, if they stop, for good (the
  monotonic clock drifts by tens of ppm: 0.2 s in an hour at 50 ppm); a change of more than
  1 s (a GNSS time correction) is counted (``time_steps``) and logged. ``time_source =
  "host"`` takes UTC from this computer's real-time clock at each sample instead (for a lab
  whose computers are synchronised by NTP/chrony/PTP and whose LLC sends no time);
  ``"vehicle"`` makes the vehicle clock itself the common clock (offset 0: the behaviour
  before issue 9, right only for leaders started at the same instant). Every NavSample
  carries the offset, ``None`` until the first valid time (the leader does not coordinate
  until then, see :mod:`medusa_onboard.roles.leader`).

A sample is only produced when its yaw rate and speed through water are no older than
``sensor_timeout``; otherwise the ATTITUDE is counted as ``incomplete``. A leader's
position is used while no older than ``sensor_timeout`` (else x = y = None).

Sent: ``SET_ACTUATOR_CONTROL_TARGET`` (time_usec = vehicle time of the command [us],
group_mlx 0, target system/component from the config, controls[0] = port,
controls[1] = starboard, controls[2] = vertical in [-1, 1] = command / 100 %,
controls[3..7] = 0), and our own
``HEARTBEAT`` every ``heartbeat_period`` from (sysid, ``own_component``): type SUBMARINE for
the follower, SURFACE_BOAT for leaders, autopilot GENERIC.

Watchdog: the link is up while the LLC's HEARTBEATs arrive. With none for
``watchdog_timeout`` (or when the port is lost) the link goes down: zero thrust is sent at
once and every command is sent as zero thrust until HEARTBEATs return; then the next
command goes through. Before the first HEARTBEAT the link is down too.

The port: opened with pyserial-asyncio-fast; if it cannot be opened or disappears (EIO,
unplugged), it is reopened with exponential back-off from ``reopen_initial`` to
``reopen_max`` [s], without raising out of the interface. The byte stream is split into
frames by :class:`~medusa_onboard.links.vehicle.base.MavParser` (resynchronises one byte after
garbage, so a valid frame behind garbage is never lost).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections.abc import AsyncIterator
from dataclasses import asdict, dataclass

import serial_asyncio_fast

from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.common.clock import Clock, MonotonicClock
from medusa_onboard.common.geo import GeoOrigin
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.vehicle.base import MavParser, VehicleInterface, mav_type, pack
from medusa_onboard.links.vehicle.config import HardwareConfig
from medusa_onboard.links.vehicle.hardware_depth import VERT, PressureDepth
from medusa_onboard.roles.core_io import NavSample

log = logging.getLogger(__name__)

N_CONTROLS = 8
MIN_UNIX_USEC = 1_577_836_800_000_000
"""2020-01-01T00:00:00Z [us since the Unix epoch]: an earlier time is not a GNSS time."""
MAX_UNIX_USEC = 4_102_444_800_000_000
"""2100-01-01T00:00:00Z [us since the Unix epoch]: a later time is garbage."""
TIME_STEP = 1.0
"""A common-clock offset change larger than this [s] is a time step (counted, logged)."""


@dataclass
class HardwareCounters:
    """Hardware-specific counters."""

    heartbeats_rx: int = 0  # LLC HEARTBEATs
    heartbeats_tx: int = 0  # our HEARTBEATs sent
    watchdog_trips: int = 0  # link up -> down for missing heartbeats
    link_ups: int = 0  # link down -> up
    commands_zeroed: int = 0  # command() calls sent as zero because the link was down
    incomplete: int = 0  # ATTITUDEs without fresh yaw rate / speed: no sample
    no_fix: int = 0  # position messages without a usable fix
    opens: int = 0  # successful port opens
    open_failures: int = 0  # failed open attempts
    port_losses: int = 0  # open port lost (EIO, unplugged)
    ignored: int = 0  # valid frames from the LLC of messages we do not use
    time_messages: int = 0  # GNSS times used for the common clock
    no_time: int = 0  # time messages without a usable UTC (0, out of range, no fix)
    time_steps: int = 0  # common-clock offset changes larger than TIME_STEP


class _SerialProtocol(asyncio.Protocol):
    def __init__(self, owner: HardwareVehicle) -> None:
        self.owner = owner
        self.lost = asyncio.Event()
        self.exc: Exception | None = None

    def data_received(self, data: bytes) -> None:
        self.owner._on_bytes(data)

    def connection_lost(self, exc: Exception | None) -> None:
        self.exc = exc
        self.lost.set()


class HardwareVehicle(VehicleInterface):
    """The onboard end of the serial MAVLink link to the LLC (see the module docstring)."""

    def __init__(
        self,
        cfg: HardwareConfig,
        sysid: int,
        origin: GeoOrigin | None = None,
        clock: Clock | None = None,
        *,
        role: str,
    ) -> None:
        super().__init__(sysid, origin, cfg.sensor_timeout, role)
        self.cfg = cfg
        self.clock = clock if clock is not None else MonotonicClock()
        self.target_system = cfg.target_system if cfg.target_system is not None else sysid
        self.hw = HardwareCounters()
        self.link_up = False
        self.last_error: str | None = None
        self._mav = mavlink.MAVLink(None, sysid, cfg.own_component)
        self._parser = MavParser()
        self._transport: asyncio.Transport | None = None
        self._proto: _SerialProtocol | None = None
        self._queue: asyncio.Queue[NavSample | None] = asyncio.Queue()
        self._tasks: list[asyncio.Task] = []
        self._armed = False
        self._last_heartbeat = -math.inf
        self._stw: tuple[float, float] | None = None  # (t, m/s)
        self._imu_rate: tuple[float, float] | None = None  # (t, rad/s)
        self.depth = PressureDepth(cfg)
        self._frame_on_port = False  # a valid frame arrived since the port was opened
        self.common_offset: float | None = 0.0 if cfg.time_source == "vehicle" else None
        """Common clock (UTC [s]) minus vehicle clock [s]; None until the first GNSS time."""

    # ------------------------------------------------------------------ lifecycle
    async def open(self) -> None:
        """Start the background tasks; the port opens (and reopens) in the background, see
        ``port_open`` and ``link_up``."""
        if self._tasks:
            return
        self._tasks = [
            asyncio.create_task(self._port_loop(), name=f"vehicle{self.sysid}-port"),
            asyncio.create_task(self._heartbeat_loop(), name=f"vehicle{self.sysid}-heartbeat"),
            asyncio.create_task(self._watchdog_loop(), name=f"vehicle{self.sysid}-watchdog"),
        ]

    async def close(self) -> None:
        if not self._tasks:
            return
        await self.zero()
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        self._tasks = []
        tr, proto = self._transport, self._proto
        self._transport = self._proto = None
        if tr is not None and proto is not None:
            tr.close()
            with contextlib.suppress(TimeoutError):  # wait until the port is really closed
                await asyncio.wait_for(proto.lost.wait(), 2.0)
        self._set_link(False)
        self._queue.put_nowait(None)

    async def samples(self) -> AsyncIterator[NavSample]:
        while True:
            s = await self._queue.get()
            if s is None:
                return
            self.counters.samples += 1
            yield s

    @property
    def port_open(self) -> bool:
        return self._transport is not None and not self._transport.is_closing()

    async def _port_loop(self) -> None:
        loop = asyncio.get_running_loop()
        backoff = self.cfg.backoff()
        while True:
            try:
                transport, proto = await serial_asyncio_fast.create_serial_connection(
                    loop, lambda: _SerialProtocol(self), self.cfg.port, baudrate=self.cfg.baudrate
                )
            except Exception as e:  # SerialException, OSError, ...: the port is not there
                self.hw.open_failures += 1
                self.last_error = f"open {self.cfg.port}: {e}"
                delay = backoff.next()
                log.debug("%s; retry in %.2f s", self.last_error, delay)
                await asyncio.sleep(delay)
                continue
            self._parser.reset()
            self._frame_on_port = False
            self._transport, self._proto = transport, proto
            self.hw.opens += 1
            log.info("vehicle link: %s open", self.cfg.port)
            self._send_heartbeat()
            await proto.lost.wait()
            self._transport = self._proto = None
            self.hw.port_losses += 1
            self.last_error = f"lost {self.cfg.port}: {proto.exc}"
            log.warning("vehicle link: %s", self.last_error)
            self._set_link(False)
            if self._frame_on_port:  # the port worked: start the back-off again
                backoff.reset()
            await asyncio.sleep(backoff.next())

    async def _heartbeat_loop(self) -> None:
        while True:
            await asyncio.sleep(self.cfg.heartbeat_period)
            try:
                self._send_heartbeat()
            except Exception:  # keep beating whatever happened
                log.exception("vehicle link: heartbeat")

    def _send_heartbeat(self) -> None:
        mode = mavlink.MAV_MODE_FLAG_AUTO_ENABLED | (
            mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self._armed else 0
        )
        status = mavlink.MAV_STATE_ACTIVE if self._armed else mavlink.MAV_STATE_STANDBY
        msg = self._mav.heartbeat_encode(
            mav_type(self.role), mavlink.MAV_AUTOPILOT_GENERIC, mode, 0, status
        )
        if self._write(pack(self._mav, msg)):
            self.hw.heartbeats_tx += 1

    async def _watchdog_loop(self) -> None:
        period = min(0.1, self.cfg.watchdog_timeout / 5.0)
        while True:
            await asyncio.sleep(period)
            try:
                self.check_watchdog()
            except Exception:  # the watchdog must outlive any bug
                log.exception("vehicle link: watchdog")

    def check_watchdog(self) -> None:
        """Take the link down (and zero thrust) if the LLC's heartbeats have stopped."""
        if self.link_up and self.clock.now() - self._last_heartbeat > self.cfg.watchdog_timeout:
            self.hw.watchdog_trips += 1
            log.warning("vehicle link: no LLC heartbeat for %.2f s", self.cfg.watchdog_timeout)
            self._set_link(False)

    def _set_link(self, up: bool) -> None:
        if up == self.link_up:
            return
        self.link_up = up
        if up:
            self.hw.link_ups += 1
        else:
            self._send_controls(self.clock.now(), 0.0, 0.0)

    # ------------------------------------------------------------------ commands
    async def command(self, t: float, cmd_port: float, cmd_stbd: float,
                      cmd_vert: float = 0.0) -> None:
        """Send thruster commands [%]; sent as zero while the link is down."""
        port, stbd = self._thrust_fraction(cmd_port), self._thrust_fraction(cmd_stbd)
        vert = self._thrust_fraction(cmd_vert)
        self._armed = True
        if not self.link_up:
            self.hw.commands_zeroed += 1
            port = stbd = vert = 0.0
        self._send_controls(t, port, stbd, vert)

    async def zero(self) -> None:
        self._armed = False
        self._send_controls(self.clock.now(), 0.0, 0.0)

    def _send_controls(self, t: float, port: float, stbd: float, vert: float = 0.0) -> None:
        controls = [0.0] * N_CONTROLS
        controls[0], controls[1], controls[VERT] = port, stbd, vert
        msg = self._mav.set_actuator_control_target_encode(
            max(0, round(t * 1e6)), 0, self.target_system, self.cfg.target_component, controls
        )
        if self._write(pack(self._mav, msg)):
            self.counters.commands += 1

    def _write(self, frame: bytes) -> bool:
        tr = self._transport
        if tr is None or tr.is_closing():
            self.counters.dropped += 1
            return False
        try:
            tr.write(frame)
        except Exception as e:  # a dying port: the port loop will notice and reopen
            self.counters.dropped += 1
            self.last_error = f"write {self.cfg.port}: {e}"
            return False
        return True

    # ------------------------------------------------------------------ reception
    def _on_bytes(self, data: bytes) -> None:
        t = self.clock.now()
        st = self._parser.stats
        bad0 = st.bad_frames + st.garbage_runs
        msgs = self._parser.feed(data)
        self.counters.malformed += st.bad_frames + st.garbage_runs - bad0
        for m in msgs:
            try:
                self._on_message(t, m)
            except Exception as e:  # a message with impossible contents must not kill us
                self.counters.malformed += 1
                self.last_error = f"{m.get_type()}: {e}"

    def _on_message(self, t: float, m: mavlink.MAVLink_message) -> None:
        src, comp = m.get_srcSystem(), m.get_srcComponent()
        if src != self.target_system or (src == self.sysid and comp == self.cfg.own_component):
            self.counters.foreign += 1
            return
        self._frame_on_port = True
        mid = m.get_msgId()
        cfg = self.cfg
        if mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            if comp != cfg.target_component:
                self.counters.foreign += 1
                return
            self.hw.heartbeats_rx += 1
            self._last_heartbeat = t
            self._set_link(True)
        elif mid == mavlink.MAVLINK_MSG_ID_ATTITUDE:
            self._on_attitude(t, m)
        elif mid == mavlink.MAVLINK_MSG_ID_SCALED_IMU:
            self._imu_rate = (t, m.zgyro / 1000.0)
        elif mid == mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT and cfg.stw_source == (
            "named_value_float"
        ):
            name = m.name.decode(errors="replace") if isinstance(m.name, bytes) else m.name
            if name == cfg.stw_name and math.isfinite(m.value):
                self._stw = (t, float(m.value))
        elif mid == mavlink.MAVLINK_MSG_ID_VFR_HUD and cfg.stw_source == "vfr_hud":
            if math.isfinite(m.airspeed):
                self._stw = (t, float(m.airspeed))
        elif mid == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT and cfg.position_source == (
            "global_position_int"
        ):
            if m.lat == 0 and m.lon == 0:
                self.hw.no_fix += 1
            else:
                self._on_fix(t, m.lat * 1e-7, m.lon * 1e-7)
        elif mid == mavlink.MAVLINK_MSG_ID_GPS_RAW_INT and "gps_raw_int" in (
            cfg.position_source, cfg.time_source
        ):
            if cfg.time_source == "gps_raw_int":
                if m.fix_type < mavlink.GPS_FIX_TYPE_2D_FIX:
                    self.hw.no_time += 1
                else:
                    self._on_utc(t, m.time_usec)
            if cfg.position_source == "gps_raw_int":
                if m.fix_type < mavlink.GPS_FIX_TYPE_3D_FIX:
                    self.hw.no_fix += 1
                else:
                    self._on_fix(t, m.lat * 1e-7, m.lon * 1e-7)
        elif mid == mavlink.MAVLINK_MSG_ID_SYSTEM_TIME and cfg.time_source == "system_time":
            self._on_utc(t, m.time_unix_usec)
        elif not self.depth.take(t, m):
            self.hw.ignored += 1

    def _on_utc(self, t: float, usec: int) -> None:
        """A UTC ``usec`` [us since the Unix epoch] valid at vehicle time ``t`` [s]."""
        if not MIN_UNIX_USEC <= usec <= MAX_UNIX_USEC:
            self.hw.no_time += 1
            return
        offset = usec / 1e6 - t
        prev = self.common_offset
        if prev is None:
            log.info("vehicle link: common clock from %s, UTC - vehicle time = %.6f s",
                     self.cfg.time_source, offset)
        elif abs(offset - prev) > TIME_STEP:
            self.hw.time_steps += 1
            log.warning("vehicle link: %s time stepped by %+.3f s", self.cfg.time_source,
                        offset - prev)
        self.common_offset = offset
        self.hw.time_messages += 1

    def _on_attitude(self, t: float, m: mavlink.MAVLink_attitude_message) -> None:
        timeout = self.cfg.sensor_timeout
        rate: float | None = None
        if self.cfg.yaw_rate_source == "attitude" and math.isfinite(m.yawspeed):
            rate = float(m.yawspeed)
        elif self._imu_rate is not None and t - self._imu_rate[0] <= timeout:
            rate = self._imu_rate[1]
        stw = self._stw
        if (
            rate is None
            or stw is None
            or t - stw[0] > timeout
            or not math.isfinite(m.yaw)
        ):
            self.hw.incomplete += 1
            return
        x, y = self._nav_position(t)
        if self.cfg.time_source == "host":
            self._on_utc(t, time.time_ns() // 1000)
        sample = NavSample(t=t, heading=wrap_pi(m.yaw), yaw_rate=rate, surge=stw[1], x=x, y=y,
                           common_offset=self.common_offset, depth=self.depth.depth(t))
        if self._queue.qsize() >= self.cfg.queue_size:
            self._queue.get_nowait()
            self.counters.overruns += 1
        self._queue.put_nowait(sample)

    def report(self) -> dict:
        rep = self._base_report()
        rep.update(kind="hardware", link_up=self.link_up, port_open=self.port_open)
        rep.update(asdict(self.hw))
        rep["reopens"] = max(0, self.hw.opens - 1)
        rep["garbage_bytes"] = self._parser.stats.garbage_bytes
        rep["last_error"] = self.last_error
        rep["time_source"] = self.cfg.time_source
        rep["common_offset"] = self.common_offset
        rep.update(depth_readings=self.depth.readings, bad_pressure=self.depth.bad_pressure)
        return rep
