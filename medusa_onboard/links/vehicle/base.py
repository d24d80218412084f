"""The vehicle interface: how the daemon reads navigation sensors and drives the thrusters.

Two implementations behind one small abstract base, as for the modem drivers:

- :class:`~medusa_onboard.links.vehicle.hil.HilVehicle`: SITL, MAVLink HIL messages in lockstep
  with the world process over UDP on loopback (PX4 style);
- :class:`~medusa_onboard.links.vehicle.hardware.HardwareVehicle`: MAVLink over a serial port to
  the vehicle's low-level controller.

Shared here: the rule that the follower never navigates on GNSS, the MAVLink frame splitter
both links use, the thruster-command sanitiser and the HEARTBEAT identity of each vehicle.

GNSS rule. Every vehicle may receive a GNSS fix (the simulator sends HIL_GPS to all of them;
a real AUV gets fixes at the surface). A leader's fix feeds navigation: NavSample.x/y is the
latest fix, held until the next one, and dropped (None) once older than the interface's
freshness limit. The follower's fix never does: its NavSample.x/y are always None and the
fix is only kept in :attr:`VehicleInterface.truth` and in the report, for logging as
ground truth.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import AsyncIterator
from dataclasses import asdict, dataclass, fields

from medusa_onboard.common.geo import GeoOrigin, LocalFrame
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.roles.core_io import NavSample

ROLES = ("follower", "leader")
"""A vehicle's role (the mission's plan says which id has which: ``Plan.role_of``)."""

_STX = mavlink.PROTOCOL_MARKER_V2
_HEADER_LEN = mavlink.HEADER_LEN_V2
_MIN_FRAME = _HEADER_LEN + 2  # header + CRC, empty payload
_SIGNATURE_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN
_IFLAG_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_KNOWN_IDS = frozenset(mavlink.mavlink_map)


def check_role(role: str) -> str:
    """``role`` if it is one of :data:`ROLES`, else ValueError."""
    if role not in ROLES:
        raise ValueError(f"role must be one of {ROLES}, got {role!r}")
    return role


def mav_type(role: str) -> int:
    """HEARTBEAT vehicle type of a vehicle of ``role``: MAV_TYPE_SUBMARINE for a follower,
    MAV_TYPE_SURFACE_BOAT for a leader (whatever its system id)."""
    return (mavlink.MAV_TYPE_SUBMARINE if check_role(role) == "follower"
            else mavlink.MAV_TYPE_SURFACE_BOAT)


def pack(mav: mavlink.MAVLink, msg: mavlink.MAVLink_message) -> bytes:
    """Encode ``msg`` as one MAVLink 2 frame with ``mav``'s ids, advancing its sequence."""
    buf = bytes(msg.pack(mav))
    mav.seq = (mav.seq + 1) & 0xFF
    return buf


@dataclass(slots=True)
class ParserStats:
    """Counters of :class:`MavParser`.

    frames         valid frames of messages in the dialect (returned)
    bad_frames     candidates with a start marker and a known message id that fail the CRC
                   or decoding (or, in packet mode, are cut short by the packet end)
    garbage_bytes  bytes that belong to no valid frame
    garbage_runs   runs of such bytes between valid frames, per call: one malformed event each
    """

    frames: int = 0
    bad_frames: int = 0
    garbage_bytes: int = 0
    garbage_runs: int = 0


class MavParser:
    """MAVLink 2 frames out of bytes, resynchronising one byte after any failing candidate.

    pymavlink's stream parser skips a whole declared frame length when a frame fails, so
    garbage can swallow the good frames behind it (REFERENCE.md section 6). This splitter
    scans for the start marker, takes the declared length, and lets pymavlink's ``decode``
    check the CRC and unpack; after a failure it resumes at the next byte, so a valid frame
    is always found whatever precedes it. Candidates with an id outside the dialect (no
    CRC_EXTRA to check them with) or unknown incompatibility flags are treated as garbage.
    Signed frames are accepted without checking the signature: these links are unsigned.

    :meth:`feed` is the byte-stream mode (serial): an incomplete frame at the end is kept
    for the next call (at most 280 bytes). :meth:`parse_packet` is the datagram mode (UDP):
    each packet is parsed on its own from a fresh state. Neither raises.
    """

    def __init__(self) -> None:
        self._mav = mavlink.MAVLink(None)
        self._buf = b""
        self.stats = ParserStats()

    def reset(self) -> None:
        """Forget a partial frame (e.g. after the port was reopened)."""
        self._buf = b""

    def feed(self, data: bytes) -> list[mavlink.MAVLink_message]:
        """Stream mode: messages completed by ``data``; a partial frame waits for more."""
        buf = self._buf + bytes(data)
        out: list[mavlink.MAVLink_message] = []
        try:
            self._buf = buf[self._scan(buf, out, final=False) :]
        except Exception:  # defensive: never let a parser bug take the link down
            self.stats.bad_frames += 1
            self._buf = b""
        return out

    def parse_datagram(self, data: bytes) -> tuple[list[mavlink.MAVLink_message], bool]:
        """Packet mode, judged: the messages of one datagram, and whether the datagram was
        malformed (it held garbage or a bad frame, or no message at all)."""
        st = self.stats
        bad0 = st.bad_frames + st.garbage_runs
        msgs = self.parse_packet(data)
        return msgs, (st.bad_frames + st.garbage_runs != bad0 or not msgs)

    def parse_packet(self, data: bytes) -> list[mavlink.MAVLink_message]:
        """Packet mode: every message in one datagram; no state kept between packets."""
        out: list[mavlink.MAVLink_message] = []
        try:
            self._scan(bytes(data), out, final=True)
        except Exception:  # defensive
            self.stats.bad_frames += 1
        return out

    def _scan(self, buf: bytes, out: list[mavlink.MAVLink_message], final: bool) -> int:
        """Append the valid messages of ``buf`` to ``out``; return the index where an
        incomplete trailing frame starts (len(buf) if none, or when ``final``)."""
        st = self.stats
        n = len(buf)
        gap = 0  # start of bytes not yet explained by a valid frame
        i = 0
        while True:
            j = buf.find(_STX, i)
            if j < 0:
                break
            if n - j < _MIN_FRAME:
                if not final:
                    self._gap(gap, j)
                    return j
                break
            flags = buf[j + 2]
            msgid = buf[j + 7] | buf[j + 8] << 8 | buf[j + 9] << 16
            if flags & ~_IFLAG_SIGNED or msgid not in _KNOWN_IDS:
                i = j + 1
                continue
            end = j + _MIN_FRAME + buf[j + 1] + (_SIGNATURE_LEN if flags else 0)
            if end > n:
                if not final:
                    self._gap(gap, j)
                    return j
                st.bad_frames += 1
                i = j + 1
                continue
            try:
                msg = self._mav.decode(bytearray(buf[j:end]))
            except Exception:  # MAVError for a bad CRC, anything else for a broken payload
                msg = None
            if msg is None or isinstance(msg, mavlink.MAVLink_bad_data):
                st.bad_frames += 1
                i = j + 1
                continue
            self._gap(gap, j)
            st.frames += 1
            out.append(msg)
            gap = i = end
        self._gap(gap, n)
        return n

    def _gap(self, start: int, stop: int) -> None:
        if stop > start:
            self.stats.garbage_bytes += stop - start
            self.stats.garbage_runs += 1


@dataclass(frozen=True, slots=True)
class GnssFix:
    """One GNSS fix: vehicle time t [s], WGS-84 lat/lon [deg], local x north / y east [m]."""

    t: float
    lat: float
    lon: float
    x: float
    y: float


@dataclass(slots=True)
class VehicleCounters:
    """Counters common to both interfaces (one increment per event)."""

    samples: int = 0  # NavSamples handed to the consumer
    commands: int = 0  # thruster commands sent (command() and zero())
    malformed: int = 0  # datagrams / byte runs / frames that were not valid or not usable
    foreign: int = 0  # valid frames from an unexpected sender, or of unexpected messages
    gnss_fixes: int = 0  # GNSS fixes received
    bad_commands: int = 0  # non-finite thruster commands, replaced by 0
    overruns: int = 0  # samples dropped because the consumer fell behind
    dropped: int = 0  # frames that could not be sent (link closed)


class VehicleInterface(ABC):
    """Navigation sensors in, thruster commands out, for one vehicle (MAVLink ``sysid``)
    of ``role`` (``"follower"``: no GNSS for navigation; ``"leader"``: GNSS).

    Times are seconds on the vehicle's clock; thruster commands are percent, positive
    forward, clamped to [-100, 100]. ``origin`` is the geographic origin of the local NED
    frame used for positions (both ends of a link must use the same one).
    """

    def __init__(self, sysid: int, origin: GeoOrigin | None, gnss_timeout: float,
                 role: str) -> None:
        if not 1 <= sysid <= 255:
            raise ValueError(f"sysid must be in 1..255, got {sysid}")
        self.sysid = sysid
        self.role = check_role(role)
        self.frame = LocalFrame(origin)
        self.uses_gnss = role == "leader"
        self.gnss_timeout = gnss_timeout
        self.gnss: GnssFix | None = None
        self.counters = VehicleCounters()

    @property
    def truth(self) -> GnssFix | None:
        """The follower's latest GNSS fix, for logging as ground truth only (None on leaders,
        whose fixes are navigation data, see :attr:`gnss`)."""
        return None if self.uses_gnss else self.gnss

    # ------------------------------------------------------------------ the interface
    @abstractmethod
    async def open(self) -> None:
        """Start the link (bind / open the port and start the background tasks)."""

    @abstractmethod
    async def close(self) -> None:
        """Zero the thrusters if possible, then stop the link. Idempotent."""

    @abstractmethod
    def samples(self) -> AsyncIterator[NavSample]:
        """Each new navigation sample, stamped on the vehicle clock; ends after close()."""

    @abstractmethod
    async def command(self, t: float, cmd_port: float, cmd_stbd: float,
                      cmd_vert: float = 0.0) -> None:
        """Send thruster commands [%] computed for vehicle time ``t`` [s]: port, starboard
        and the vertical thrusters (+ pushes down; 0 on a surface vehicle)."""

    @abstractmethod
    async def zero(self) -> None:
        """Thrust off now (on stop, on a watchdog)."""

    @abstractmethod
    def report(self) -> dict:
        """Counters and link state, for logs and telemetry (JSON-serialisable values)."""

    # ------------------------------------------------------------------ helpers
    def _on_fix(self, t: float, lat: float, lon: float) -> None:
        x, y = self.frame.to_local(lat, lon)
        self.gnss = GnssFix(t, lat, lon, x, y)
        self.counters.gnss_fixes += 1

    def _nav_position(self, t: float) -> tuple[float | None, float | None]:
        """Position for a NavSample at time t: the latest fresh fix, leaders only."""
        fix = self.gnss
        if not self.uses_gnss or fix is None or t - fix.t > self.gnss_timeout:
            return None, None
        return fix.x, fix.y

    def _thrust_fraction(self, pct: float) -> float:
        """Thruster command [%] -> MAVLink actuator value in [-1, 1]; non-finite -> 0."""
        if not math.isfinite(pct):
            self.counters.bad_commands += 1
            return 0.0
        return max(-100.0, min(100.0, float(pct))) / 100.0

    def _base_report(self) -> dict:
        rep: dict = {"sysid": self.sysid, "role": self.role, "uses_gnss": self.uses_gnss}
        rep.update({f.name: getattr(self.counters, f.name) for f in fields(self.counters)})
        rep["gnss"] = asdict(self.gnss) if self.gnss is not None else None
        rep["truth"] = asdict(self.truth) if self.truth is not None else None
        return rep
