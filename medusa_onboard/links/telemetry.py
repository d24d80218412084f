"""GCS telemetry: MAVLink 2 over UDP that standard ground stations understand.

Sent, as system ``sysid``, component 1 (MAV_COMP_ID_AUTOPILOT1), to the configured GCS
address (default 127.0.0.1:14550) and to every ground station that has sent us a valid
frame (up to ``max_peers``):

- ``HEARTBEAT`` every ``heartbeat_period`` of *wall* time (:meth:`GcsLink.heartbeat`, from
  a daemon task, so a ground station sees the vehicle even while the SITL world is paused):
  type MAV_TYPE_SUBMARINE (12) for the follower (sysid 1), MAV_TYPE_SURFACE_BOAT (11) for
  the leaders, autopilot MAV_AUTOPILOT_GENERIC, base_mode AUTO_ENABLED (+ HIL_ENABLED in
  SITL, + SAFETY_ARMED while thrusters are commanded, + CUSTOM_MODE_ENABLED once the role
  core has a mode), custom_mode the role core's mode (MEDUSA_FOLLOWER_MODE or
  MEDUSA_LEADER_MODE of the dialect), system_status STANDBY / ACTIVE / CRITICAL (vehicle
  link lost) / POWEROFF (last one, on stop);
- ``STATUSTEXT`` on every mode change (:meth:`GcsLink.statustext`: the mode and its reason,
  50 characters);
- at ``stream_rate`` Hz of *vehicle* time (:meth:`GcsLink.publish`, from the control loop):
  ``ATTITUDE`` (roll = pitch = 0, yaw = heading [rad, NED], yawspeed [rad/s]),
  ``GLOBAL_POSITION_INT`` when the vehicle has a position (the leaders' GNSS: lat/lon by
  :mod:`medusa_onboard.common.geo` around the configured origin, never 0/0; vx/vy from surge and
  heading [cm/s], hdg [cdeg]), and one ``NAMED_VALUE_FLOAT`` per finite value given
  (names of at most 10 characters, time_boot_ms = vehicle time [ms]).

A stream burst (and a parameter list) goes out as one datagram holding several frames:
ground stations parse a UDP link as a byte stream.

Received traffic (read by :meth:`GcsLink.poll`, called when the socket is readable) never
disturbs the vehicle: each datagram is split into frames by the resynchronising
:class:`~medusa_onboard.links.vehicle.base.MavParser`; garbage is counted. ``HEARTBEAT`` marks
the GCS alive; ``COMMAND_LONG`` / ``COMMAND_INT`` addressed to us (or broadcast) get a
``COMMAND_ACK`` with MAV_RESULT_UNSUPPORTED; ``PARAM_REQUEST_LIST`` gets the small
read-only parameter set given at construction (PARAM_VALUE, REAL32), ``PARAM_REQUEST_READ``
one of them, ``PARAM_SET`` the unchanged value back; everything else (FTP, mission
protocol, ...) is counted as ignored.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass

from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.common.geo import GeoOrigin, LocalFrame
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.datagram import DatagramEndpoint
from medusa_onboard.links.vehicle.base import MavParser, mav_type, pack
from medusa_onboard.roles.core_io import NavSample

log = logging.getLogger(__name__)

GCS_COMPID = 1  # MAV_COMP_ID_AUTOPILOT1: a ground station creates a vehicle for it
NAME_LEN = 10  # NAMED_VALUE_FLOAT.name
PARAM_ID_LEN = 16
_UINT32 = 0xFFFFFFFF

STANDBY = mavlink.MAV_STATE_STANDBY
ACTIVE = mavlink.MAV_STATE_ACTIVE
CRITICAL = mavlink.MAV_STATE_CRITICAL
POWEROFF = mavlink.MAV_STATE_POWEROFF

Tap = Callable[[bytes], None]


@dataclass(slots=True)
class GcsStats:
    """Counters of a :class:`GcsLink`, one increment per event."""

    heartbeats_out: int = 0
    statustexts_out: int = 0
    streams_out: int = 0  # stream bursts (ATTITUDE + position + values) sent
    frames_out: int = 0
    send_errors: int = 0
    datagrams_in: int = 0
    frames_in: int = 0
    malformed: int = 0  # datagrams with bytes that are no valid frame
    gcs_heartbeats: int = 0
    commands_nacked: int = 0  # COMMAND_LONG / COMMAND_INT answered UNSUPPORTED
    param_requests: int = 0  # PARAM_REQUEST_LIST / _READ / PARAM_SET answered
    ignored: int = 0  # valid frames we do not act on (or not addressed to us)
    peers_learnt: int = 0


class GcsLink:
    """MAVLink link of vehicle ``sysid`` to ground stations (see the module docstring).

    ``local`` is the (host, port) we bind (port 0: ephemeral), ``targets`` where telemetry
    goes. ``params`` is the read-only parameter set (id -> value). ``tap`` receives every
    frame sent or received (the .tlog). ``hil`` adds MAV_MODE_FLAG_HIL_ENABLED.
    """

    def __init__(
        self,
        sysid: int,
        local: tuple[str, int],
        targets: Sequence[tuple[str, int]],
        *,
        stream_rate: float = 2.0,
        origin: GeoOrigin | None = None,
        params: Mapping[str, float] | None = None,
        max_peers: int = 4,
        hil: bool = False,
        tap: Tap | None = None,
        wall_clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not 1 <= sysid <= 255:
            raise ValueError(f"sysid must be in 1..255, got {sysid}")
        if stream_rate <= 0:
            raise ValueError("stream_rate must be > 0")
        self.sysid = sysid
        self.local = (local[0], int(local[1]))
        self.targets: list[tuple[str, int]] = [(h, int(p)) for h, p in targets]
        self._configured = len(self.targets)
        self.stream_period = 1.0 / stream_rate
        self.frame = LocalFrame(origin)
        self.params = dict(params or {})
        for pid in self.params:
            if not 1 <= len(pid) <= PARAM_ID_LEN:
                raise ValueError(f"parameter id {pid!r} must have 1..16 characters")
        self.max_peers = max_peers
        self.hil = hil
        self.tap = tap
        self.stats = GcsStats()
        self.state = STANDBY
        self.armed = False
        self.custom_mode = 0  # the role core's mode, MEDUSA_FOLLOWER_MODE / _LEADER_MODE
        self.last_gcs_heartbeat: float | None = None  # wall clock of the last one
        self._wall = wall_clock
        self._mav = mavlink.MAVLink(None, sysid, GCS_COMPID)
        self._parser = MavParser()
        self._udp = DatagramEndpoint(self.local, name="gcs", broadcast=True)
        self._next_stream: float | None = None

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        """Bind the socket (non-blocking, broadcast allowed). Raises OSError."""
        self._udp.open()

    def close(self) -> None:
        self._udp.close()

    def fileno(self) -> int:
        return self._udp.fileno()

    @property
    def local_address(self) -> tuple[str, int] | None:
        return self._udp.local_address

    def gcs_alive(self, timeout: float = 5.0) -> bool:
        """A GCS HEARTBEAT arrived within ``timeout`` wall seconds."""
        t = self.last_gcs_heartbeat
        return t is not None and self._wall() - t <= timeout

    # ------------------------------------------------------------------ sending
    def _send(self, msg: mavlink.MAVLink_message, to: tuple[str, int] | None = None) -> None:
        self._send_frames([self._frame(msg)], to)

    def _frame(self, msg: mavlink.MAVLink_message) -> bytes:
        frame = pack(self._mav, msg)
        if self.tap is not None:
            self.tap(frame)
        return frame

    def _send_frames(self, frames: list[bytes], to: tuple[str, int] | None = None) -> None:
        """One datagram holding ``frames`` to ``to`` (default: every target). Ground
        stations parse a UDP link as a byte stream, so several frames per datagram are fine
        and cost one system call instead of one per frame."""
        if not self._udp.is_open or not frames:
            return
        data = b"".join(frames)
        for addr in (to,) if to is not None else self.targets:
            if self._udp.send_to(data, addr):
                self.stats.frames_out += len(frames)
            else:  # nobody listening (ICMP), no route, buffer full
                self.stats.send_errors += 1

    def heartbeat(self, state: int | None = None) -> None:
        """Send one HEARTBEAT (``state`` updates :attr:`state` first)."""
        if state is not None:
            self.state = state
        mode = mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        if self.custom_mode:
            mode |= mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.hil:
            mode |= mavlink.MAV_MODE_FLAG_HIL_ENABLED
        if self.armed:
            mode |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        self._send(self._mav.heartbeat_encode(
            mav_type(self.sysid), mavlink.MAV_AUTOPILOT_GENERIC, mode, self.custom_mode,
            self.state))
        self.stats.heartbeats_out += 1

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_NOTICE) -> None:
        """Send one STATUSTEXT (``text`` cut to the field's 50 bytes)."""
        self._send(self._mav.statustext_encode(severity, text.encode()[:50]))
        self.stats.statustexts_out += 1

    def due(self, t: float) -> bool:
        """True when a stream burst is due at vehicle time ``t`` [s]."""
        return self._next_stream is None or t >= self._next_stream - 1e-9

    def publish(self, t: float, nav: NavSample | None, values: Mapping[str, float]) -> bool:
        """Send the stream burst for vehicle time ``t`` if due; returns whether it did.

        Raises ValueError for a value name longer than 10 characters.
        """
        if not self.due(t):
            return False
        nxt = self._next_stream if self._next_stream is not None else t
        while nxt <= t + 1e-9:
            nxt += self.stream_period
        self._next_stream = nxt
        ms = max(0, round(t * 1000.0)) & _UINT32
        mav = self._mav
        frames = []
        if nav is not None:
            psi = wrap_pi(nav.heading)
            frames.append(self._frame(mav.attitude_encode(ms, 0.0, 0.0, psi, 0.0, 0.0,
                                                          nav.yaw_rate)))
            if nav.x is not None and nav.y is not None:
                lat, lon = self.frame.to_latlon_e7(nav.x, nav.y)
                if lat != 0 or lon != 0:
                    vx = _int16(100.0 * nav.surge * math.cos(psi))
                    vy = _int16(100.0 * nav.surge * math.sin(psi))
                    hdg = round(math.degrees(psi) % 360.0 * 100.0) % 36000
                    frames.append(self._frame(mav.global_position_int_encode(
                        ms, lat, lon, 0, 0, vx, vy, 0, hdg)))
        for name, v in values.items():
            if len(name) > NAME_LEN:
                raise ValueError(f"NAMED_VALUE_FLOAT name {name!r} is longer than 10 characters")
            if math.isfinite(v):
                frames.append(self._frame(mav.named_value_float_encode(ms, name.encode(),
                                                                       float(v))))
        self._send_frames(frames)
        self.stats.streams_out += 1
        return True

    # ------------------------------------------------------------------ receiving
    def poll(self) -> int:
        """Read and handle every datagram waiting (non-blocking); returns how many.
        Never raises."""
        n = 0
        for data, addr in self._udp.datagrams():
            n += 1
            try:
                self._on_datagram(data, addr)
            except Exception:  # defensive: a GCS must never take the vehicle down
                self.stats.malformed += 1
                log.exception("gcs: datagram from %s handling failed", addr)
        return n

    def _on_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        st = self.stats
        st.datagrams_in += 1
        msgs, malformed = self._parser.parse_datagram(data)
        if malformed:
            st.malformed += 1
        for m in msgs:
            st.frames_in += 1
            if self.tap is not None:
                self.tap(bytes(m.get_msgbuf()))
            if m.get_srcSystem() == self.sysid:  # our own frame looped back
                st.ignored += 1
                continue
            self._learn(addr)
            self._on_message(m, addr)

    def _learn(self, addr: tuple[str, int]) -> None:
        addr = (addr[0], int(addr[1]))
        if addr in self.targets or len(self.targets) - self._configured >= self.max_peers:
            return
        self.targets.append(addr)
        self.stats.peers_learnt += 1
        log.info("gcs: ground station at %s:%d", *addr, extra={"event": "link", "link": "gcs",
                                                              "state": "up", "peer": list(addr)})

    def _for_us(self, target_system: int, target_component: int) -> bool:
        return target_system in (0, self.sysid) and target_component in (0, GCS_COMPID)

    def _on_message(self, m: mavlink.MAVLink_message, addr: tuple[str, int]) -> None:
        st = self.stats
        mid = m.get_msgId()
        if mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            st.gcs_heartbeats += 1
            self.last_gcs_heartbeat = self._wall()
        elif mid in (mavlink.MAVLINK_MSG_ID_COMMAND_LONG, mavlink.MAVLINK_MSG_ID_COMMAND_INT):
            if not self._for_us(m.target_system, m.target_component):
                st.ignored += 1
                return
            st.commands_nacked += 1
            self._send(self._mav.command_ack_encode(
                m.command, mavlink.MAV_RESULT_UNSUPPORTED, 0, 0,
                m.get_srcSystem(), m.get_srcComponent()), to=addr)
        elif mid == mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
            if not self._for_us(m.target_system, m.target_component):
                st.ignored += 1
                return
            st.param_requests += 1
            self._send_frames([self._param_frame(i, pid) for i, pid in enumerate(self.params)],
                              to=addr)
        elif mid in (mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ, mavlink.MAVLINK_MSG_ID_PARAM_SET):
            if not self._for_us(m.target_system, m.target_component):
                st.ignored += 1
                return
            pid = _text(m.param_id)
            ids = list(self.params)
            index = getattr(m, "param_index", -1)
            if mid == mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ and 0 <= index < len(ids):
                pid = ids[index]
            if pid not in self.params:
                st.ignored += 1
                return
            st.param_requests += 1
            self._send_frames([self._param_frame(ids.index(pid), pid)], to=addr)
        else:
            st.ignored += 1

    def _param_frame(self, index: int, pid: str) -> bytes:
        return self._frame(self._mav.param_value_encode(
            pid.encode(), float(self.params[pid]), mavlink.MAV_PARAM_TYPE_REAL32,
            len(self.params), index))

    def report(self) -> dict:
        rep: dict = asdict(self.stats)
        rep["local"] = list(self.local_address or self.local)
        rep["targets"] = [list(t) for t in self.targets]
        return rep


def _int16(v: float) -> int:
    return max(-32767, min(32767, round(v)))


def _text(v: bytes | str) -> str:
    s = v.decode("ascii", errors="replace") if isinstance(v, bytes | bytearray) else str(v)
    return s.rstrip("\x00")
