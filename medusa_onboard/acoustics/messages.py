"""Transport-neutral acoustic messages and their MAVLink 2 encoding.

The acoustic link carries three messages of the ``medusa`` dialect (``dialect/medusa.xml``):
``MEDUSA_RANGE_PING`` (follower -> one leader, or every leader: target 0), ``MEDUSA_RANGE_REPLY``
(leader -> pinger, with the leader's heading in one byte) and ``MEDUSA_LEADER_FRAME`` (a
leader's scheduled frame of the ``owtt`` scheme). The application sees them as the frozen
dataclasses :class:`RangePing`, :class:`RangeReply` and :class:`LeaderFrame`;
:class:`AcousticCodec` turns them into unsigned MAVLink 2 frames (14 or 15 bytes, 16 with a
ping's depth or a reply's crab, 18 with a reply's lateness; a leader frame 17, 18 with its
crab: :data:`LEADER_FRAME_BYTES`) and parses received modem *packets*.

Parsing is packet-oriented. A modem hands over one packet at a time; each packet is parsed
on its own, from a fresh state, so garbage costs only the packet it arrived in (a
byte-stream parser can swallow following frames while it resynchronises). The parser is a
small MAVLink 2 frame splitter written here rather than pymavlink's ``MAVLink`` stream
parser: it scans for the start marker, checks the CRC-16/MCRF4XX with the ``CRC_EXTRA`` of
the generated dialect (so it also recognises every ``common.xml`` message), and resumes one
byte after any candidate that fails, so a valid frame behind garbage in the same packet is
still found. It keeps no parser state between packets, accounts for every dropped frame
and byte by reason (:class:`ParseStats`), and costs about 2 us per good frame (a fresh
pymavlink parser per packet costs about 8 us). Headers, message ids, CRC extras and
payload layouts all come from the generated ``medusa.py``; the tests check our frames
against pymavlink's encoder and parser byte for byte.

Residual risk: MAVLink's CRC-16 catches every error of 1 to 3 flipped bits within the
frame it covers, but a flip in the *length* byte moves where the CRC is read, and such a
frame passes with probability about 2**-16. Measured here: 1 false accept in 2.3 million
single-bit flips of random ping/reply frames, none in 200,000 frames each with 2, 3, 4 or
8 flipped bits. Downstream outlier rejection must tolerate the rare bogus message.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Collection
from dataclasses import dataclass, fields

from medusa_onboard.acoustics.depth_byte import byte_to_depth, depth_to_byte
from medusa_onboard.common.angles import wrap_pi

try:  # Rust CRC shipped as an optional pymavlink dependency; ~10x faster than pure Python
    from fastcrc.crc16 import mcrf4xx as _fast_crc
except ImportError:  # pragma: no cover - exercised only where fastcrc is missing
    _fast_crc = None

HEADING_STEP = 2.0 * math.pi / 256.0
"""Resolution of the heading byte: 360/256 deg = 1.40625 deg, in radians."""

CRAB_STEP = 0.25 * math.pi / 180.0
"""Resolution of the reply's crab byte (signed): 0.25 deg, in radians; +-127 steps."""

LATE_STEP = 1e-5
"""Resolution of the reply's lateness field [s]: 10 us."""

LATE_UNKNOWN = 0xFFFF
"""The lateness field's value for 655.35 ms or more, or unknown."""

_STX = 0xFD  # MAVLink 2 start-of-frame marker
_HEADER_LEN = 10  # STX, len, incompat, compat, seq, sysid, compid, msgid (3 bytes LE)
_CRC_LEN = 2
_SIGNATURE_LEN = 13
_IFLAG_SIGNED = 0x01
_MIN_FRAME = _HEADER_LEN + _CRC_LEN  # senders keep >= 1 payload byte; 0 is still parseable

# Bound from the generated dialect by _load_dialect() when the first codec is built (or a
# name is asked for): importing medusa.py takes about 0.5 s, which reading a configuration
# (RangingConfig, FollowerConfig) should not pay.
PING_MSGID: int
REPLY_MSGID: int
FRAME_MSGID: int
_DIALECT_NAMES = ("_PING", "_REPLY", "PING_MSGID", "REPLY_MSGID", "_CRC_EXTRA", "_PING_IDX",
                  "_REPLY_IDX", "_PING_SIZE", "_REPLY_SIZE", "_FRAME", "FRAME_MSGID",
                  "_FRAME_IDX", "_FRAME_SIZE")

BROADCAST = 0
"""A ping's ``target`` that every leader answers, each after its own delay."""

LEADER_FRAME_BYTES = 18
"""The longest MEDUSA_LEADER_FRAME on the wire: 10 header + 6 payload + 2 CRC bytes."""

SLOT_WRAP = 65536
"""A leader frame's slot number is sent modulo this (16 bits)."""

PROGRESS_STEP = 0.1
"""Resolution of a leader frame's path progress [m]; saturated at 65535 steps."""


def _make_crc_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
        table.append(crc)
    return tuple(table)


_CRC_TABLE = _make_crc_table()


def _crc_py(data: bytes, crc: int = 0xFFFF) -> int:
    table = _CRC_TABLE
    for b in data:
        crc = (crc >> 8) ^ table[(crc ^ b) & 0xFF]
    return crc


def _crc(data: bytes, crc_extra: bytes) -> int:
    """MAVLink CRC-16/MCRF4XX of ``data`` (a frame without its start marker, up to the end of
    the payload) followed by the message's CRC_EXTRA byte."""
    if _fast_crc is not None:
        return _fast_crc(crc_extra, _fast_crc(data))
    return _crc_py(crc_extra, _crc_py(data))


def heading_to_byte(psi: float) -> int:
    """Heading psi (rad, NED: 0 = north, clockwise positive, any value) -> byte 0..255.

    Rounded to the nearest 360/256 deg step (halves round up) and wrapped, so the error of
    ``byte_to_heading(heading_to_byte(psi))`` is at most half a step (0.703 deg).
    Raises ValueError for a non-finite angle.
    """
    if not math.isfinite(psi):
        raise ValueError(f"heading must be finite, got {psi!r}")
    return math.floor(psi / HEADING_STEP + 0.5) % 256


def crab_to_byte(crab: float) -> int:
    """Crab angle [rad] -> signed byte: nearest 0.25 deg step, saturated at +-127 steps
    (+-31.75 deg); a non-finite angle is sent as 0."""
    if not math.isfinite(crab):
        return 0
    return max(-127, min(127, math.floor(crab / CRAB_STEP + 0.5)))


def late_to_steps(late: float) -> int:
    """A reply's lateness [s] -> its 16-bit field: nearest 10 us step (7.5 mm of range at
    1500 m/s, so the rounding costs at most 3.75 mm); negative (the reply cannot leave
    early: a driver's rounding) is 0; 655.35 ms or more, or not finite, is
    :data:`LATE_UNKNOWN`."""
    if not math.isfinite(late):
        return LATE_UNKNOWN
    return max(0, min(LATE_UNKNOWN, math.floor(late / LATE_STEP + 0.5)))


def steps_to_late(steps: int) -> float:
    """The 16-bit lateness field -> seconds; :data:`LATE_UNKNOWN` -> ``math.inf``."""
    return math.inf if steps >= LATE_UNKNOWN else steps * LATE_STEP


def progress_to_steps(progress: float) -> int:
    """A leader frame's path progress [m] -> its 16-bit field: nearest 0.1 m step,
    saturated at 0 and 65535 (a non-finite progress is sent as 0)."""
    if not math.isfinite(progress):
        return 0
    return max(0, min(0xFFFF, math.floor(progress / PROGRESS_STEP + 0.5)))


def byte_to_heading(b: int) -> float:
    """Heading byte 0..255 -> heading in rad, NED, wrapped to [-pi, pi) (128 -> -pi)."""
    if not 0 <= b <= 255:
        raise ValueError(f"heading byte must be in 0..255, got {b!r}")
    return wrap_pi(b * HEADING_STEP)


@dataclass(frozen=True, slots=True)
class RangePing:
    """Two-way ranging request from node ``src`` to node ``target`` (MAVLink system ids).

    ``seq`` (0..255) is the ranging sequence number, echoed by the reply; it is independent
    of the MAVLink packet sequence of the frame that carries the message. ``status`` (0..15)
    is the pinger's mode (MEDUSA_FOLLOWER_MODE; 0 = not reported): the submerged
    follower's mode reaches the surface on its pings, at no extra transmission. ``depth``
    [m, positive down] is its depth as the byte carries it (0.25 m steps, 0 .. 63.5 m:
    :mod:`~medusa_onboard.acoustics.depth_byte`); None = not sent (the ping of today).
    """

    src: int
    target: int
    seq: int
    status: int = 0
    depth: float | None = None


@dataclass(frozen=True, slots=True)
class RangeReply:
    """Answer of ``src`` to the ping ``seq`` of ``target``, with ``src``'s heading.

    ``heading`` is in rad (NED, 0 = north, clockwise), as decoded from the 1-byte field:
    within half a step (0.703 deg) of the sender's heading, wrapped to [-pi, pi). ``crab``
    [rad] is the sender's crab angle (heading minus path tangent, low-passed; + =
    clockwise), in 0.25 deg steps within +-31.75 deg; 0 when the sender does not send it.
    ``late`` [s] is how late the reply started after its nominal instant (the ping's
    reception start plus the turnaround), as the sender's modem driver measured it, in
    10 us steps (:func:`late_to_steps`); ``math.inf`` when it was 655.35 ms or more or
    unknown (the range is then discarded); 0 on a modem that starts replies exactly.
    """

    src: int
    target: int
    seq: int
    heading: float
    crab: float = 0.0
    late: float = 0.0


@dataclass(frozen=True, slots=True)
class LeaderFrame:
    """A leader's scheduled frame (``owtt``): sent exactly at the start of schedule slot
    ``slot`` on GNSS time, which dates it; it carries the leader's ``heading`` [rad] and
    ``crab`` [rad] as a :class:`RangeReply` does and its centre-path parameter
    ``progress`` [m] (0.1 m steps, 0 .. 6553.5 m). On the wire ``slot`` is sent modulo
    :data:`SLOT_WRAP`; a decoded frame holds that 16-bit value (the follower resolves the
    wrap on its clock: :meth:`~medusa_onboard.acoustics.owtt_schedule.OwttConfig.unwrap`)."""

    src: int
    slot: int
    heading: float = 0.0
    progress: float = 0.0
    crab: float = 0.0


AcousticMessage = RangePing | RangeReply | LeaderFrame


@dataclass(slots=True)
class ParseStats:
    """Counters kept by :class:`AcousticCodec`, one increment per event.

    packets         calls to ``decode``
    frames_ok       frames returned as messages
    bad_crc         complete frames (known message id) whose CRC fails
    truncated       frames cut short: header or declared length runs past the packet end
                    or into the next valid frame
    unknown_msgid   frames with a valid CRC but a message other than ours (e.g. a
                    ``common.xml`` HEARTBEAT), or complete frames with an id not in the dialect
    unknown_system  valid frames from a system id not in ``known_systems``
    duplicates      valid frames with the same source and MAVLink packet seq as the last
                    accepted frame from that source (a modem retransmission)
    garbage_bytes   bytes that belong to no frame candidate at all
    own_echo        valid frames carrying our own system id (our transmission heard back)
    signed          valid signed frames: dropped, the acoustic link is unsigned by design
    internal_errors packets abandoned after an unexpected exception (should stay 0)
    """

    packets: int = 0
    frames_ok: int = 0
    bad_crc: int = 0
    truncated: int = 0
    unknown_msgid: int = 0
    unknown_system: int = 0
    duplicates: int = 0
    garbage_bytes: int = 0
    own_echo: int = 0
    signed: int = 0
    internal_errors: int = 0

    def as_dict(self) -> dict[str, int]:
        """The counters by name, e.g. for a link report or telemetry."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _load_dialect() -> None:
    """Bind the message classes, ids, CRC extras and payload layouts of the dialect."""
    global _PING, _REPLY, PING_MSGID, REPLY_MSGID, _CRC_EXTRA
    global _PING_IDX, _REPLY_IDX, _PING_SIZE, _REPLY_SIZE
    global _FRAME, FRAME_MSGID, _FRAME_IDX, _FRAME_SIZE
    if "_CRC_EXTRA" in globals():
        return
    from medusa_onboard.dialect import medusa as dialect

    _PING = dialect.MAVLink_medusa_range_ping_message
    _REPLY = dialect.MAVLink_medusa_range_reply_message
    PING_MSGID = _PING.id
    REPLY_MSGID = _REPLY.id
    _PING_IDX = tuple(_PING.ordered_fieldnames.index(n)
                      for n in ("target_system", "seq", "status", "depth"))
    _REPLY_IDX = tuple(_REPLY.ordered_fieldnames.index(n)
                       for n in ("target_system", "seq", "heading", "crab", "late"))
    _PING_SIZE = _PING.unpacker.size
    _REPLY_SIZE = _REPLY.unpacker.size
    _FRAME = dialect.MAVLink_medusa_leader_frame_message
    FRAME_MSGID = _FRAME.id
    _FRAME_IDX = tuple(_FRAME.ordered_fieldnames.index(n)
                       for n in ("slot", "heading", "crab", "progress"))
    _FRAME_SIZE = _FRAME.unpacker.size
    _CRC_EXTRA = {mid: bytes((cls.crc_extra,)) for mid, cls in dialect.mavlink_map.items()}


def __getattr__(name: str) -> object:
    """The dialect-derived module attributes, loaded on first access (PEP 562)."""
    if name in _DIALECT_NAMES:
        _load_dialect()
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


_HEADER = struct.Struct("<BBBBBBBHB")  # msgid as 16-bit low part + 8-bit high part


class AcousticCodec:
    """One per vehicle. Encodes outgoing messages as MAVLink 2 frames (own sysid, component
    id, MAVLink packet sequence incrementing) and parses received *packets*.

    ``known_systems`` are the system ids whose frames are accepted (our own id is always
    rejected as an echo, whether listed or not). ``decode`` returns every valid message from
    a known system, whoever it is addressed to: filtering on ``target`` is the caller's job.
    """

    def __init__(self, sysid: int, known_systems: Collection[int], compid: int = 1) -> None:
        if not 1 <= sysid <= 255:
            raise ValueError(f"sysid must be in 1..255, got {sysid}")
        if not 0 <= compid <= 255:
            raise ValueError(f"compid must be in 0..255, got {compid}")
        _load_dialect()
        self.sysid = sysid
        self.compid = compid
        self.known_systems = frozenset(known_systems)
        self.stats = ParseStats()
        self._tx_seq = 0
        self._last_rx_seq: dict[int, int] = {}

    # ------------------------------------------------------------------ encoding
    def encode(self, msg: AcousticMessage) -> bytes:
        """One unsigned MAVLink 2 frame for ``msg`` (at most 18 bytes; zero trailing fields
        cost nothing: a ping is 14 bytes without status and depth, a reply 15 without crab
        and lateness, 16 with a crab, 18 with a lateness).

        ``msg.src`` must be our sysid. Each call uses the next MAVLink packet sequence number
        (0, 1, ... 255, 0, ...). Raises ValueError for out-of-range fields.
        """
        if msg.src != self.sysid:
            raise ValueError(f"message src {msg.src} is not this codec's sysid {self.sysid}")
        if type(msg) is RangePing:
            cls, idx = _PING, _PING_IDX
            if not 0 <= msg.status <= 15:
                raise ValueError(f"RangePing status out of 0..15: {msg.status!r}")
            values = [msg.target, msg.seq, msg.status, depth_to_byte(msg.depth)]
        elif type(msg) is RangeReply:
            cls, idx = _REPLY, _REPLY_IDX
            values = [msg.target, msg.seq, heading_to_byte(msg.heading)]
        elif type(msg) is LeaderFrame:
            cls, idx = _FRAME, _FRAME_IDX
            values = [heading_to_byte(msg.heading)]
            idx = idx[1:]
        else:
            raise TypeError(f"cannot encode {type(msg).__name__}")
        ordered = [0] * len(cls.ordered_fieldnames)  # one value per field (the lateness is 2 bytes)
        for i, v in zip(idx, values, strict=False):
            if not 0 <= v <= 255:
                raise ValueError(f"{type(msg).__name__} field out of 0..255: {v!r}")
            ordered[i] = v
        if cls is _REPLY:
            ordered[idx[3]] = crab_to_byte(msg.crab)
            ordered[idx[4]] = late_to_steps(msg.late)
        elif cls is _FRAME:
            ordered[_FRAME_IDX[0]] = msg.slot % SLOT_WRAP
            ordered[_FRAME_IDX[2]] = crab_to_byte(msg.crab)
            ordered[_FRAME_IDX[3]] = progress_to_steps(msg.progress)
        payload = cls.unpacker.pack(*ordered)
        plen = len(payload)
        while plen > 1 and payload[plen - 1] == 0:  # MAVLink 2 trailing-zero truncation
            plen -= 1
        msgid = cls.id
        header = _HEADER.pack(
            _STX, plen, 0, 0, self._tx_seq, self.sysid, self.compid, msgid & 0xFFFF, msgid >> 16
        )
        self._tx_seq = (self._tx_seq + 1) & 0xFF
        body = header + payload[:plen]
        crc = _crc(body[1:], _CRC_EXTRA[msgid])
        return body + bytes((crc & 0xFF, crc >> 8))

    # ------------------------------------------------------------------ decoding
    def decode(self, packet: bytes) -> list[AcousticMessage]:
        """Parse one received packet (any bytes) into messages; never raises.

        The packet may hold several concatenated frames, with garbage anywhere. Dropped
        frames and bytes are counted in :attr:`stats`.
        """
        st = self.stats
        st.packets += 1
        out: list[AcousticMessage] = []
        try:
            self._decode_into(bytes(packet), out)
        except Exception:  # defensive: a parser bug must not take the vehicle down
            st.internal_errors += 1
        return out

    def _decode_into(self, buf: bytes, out: list[AcousticMessage]) -> None:
        n = len(buf)
        i = buf.find(_STX)
        gap_start = 0  # start of the bytes not yet explained by a CRC-valid frame
        while 0 <= i <= n - _MIN_FRAME:
            flags = buf[i + 2]
            if flags & ~_IFLAG_SIGNED:  # unknown incompatibility flag: not a frame we parse
                i = buf.find(_STX, i + 1)
                continue
            msgid = buf[i + 7] | buf[i + 8] << 8 | buf[i + 9] << 16
            crc_extra = _CRC_EXTRA.get(msgid)
            end = i + _HEADER_LEN + buf[i + 1]  # end of payload = start of CRC
            frame_end = end + _CRC_LEN + (_SIGNATURE_LEN if flags else 0)
            if (
                crc_extra is None
                or frame_end > n
                or _crc(buf[i + 1 : end], crc_extra) != buf[end] | buf[end + 1] << 8
            ):
                i = buf.find(_STX, i + 1)
                continue
            if gap_start < i:
                self._account_gap(buf, gap_start, i)
            self._accept(buf, i, end, flags, msgid, out)
            gap_start = i = frame_end
            if i < n:
                i = buf.find(_STX, i)
        if gap_start < n:
            self._account_gap(buf, gap_start, n)

    def _accept(
        self, buf: bytes, i: int, end: int, flags: int, msgid: int, out: list[AcousticMessage]
    ) -> None:
        """Classify a CRC-valid frame ``buf[i:...]``; append its message if it passes."""
        st = self.stats
        if msgid == PING_MSGID:
            cls, size = _PING, _PING_SIZE
        elif msgid == REPLY_MSGID:
            cls, size = _REPLY, _REPLY_SIZE
        elif msgid == FRAME_MSGID:
            cls, size = _FRAME, _FRAME_SIZE
        else:
            st.unknown_msgid += 1
            return
        if flags:
            st.signed += 1
            return
        src = buf[i + 5]
        if src == self.sysid:
            st.own_echo += 1
            return
        if src not in self.known_systems:
            st.unknown_system += 1
            return
        seq = buf[i + 4]
        if self._last_rx_seq.get(src) == seq:
            st.duplicates += 1
            return
        self._last_rx_seq[src] = seq
        payload = buf[i + _HEADER_LEN : end]
        if len(payload) < size:  # undo trailing-zero truncation
            payload += bytes(size - len(payload))
        v = cls.unpacker.unpack_from(payload)
        if cls is _PING:
            a, b, c, e = _PING_IDX
            out.append(RangePing(src, v[a], v[b], v[c] & 0x0F, byte_to_depth(v[e])))
        elif cls is _REPLY:
            a, b, c, e, f = _REPLY_IDX
            out.append(RangeReply(src, v[a], v[b], byte_to_heading(v[c]), v[e] * CRAB_STEP,
                                  steps_to_late(v[f])))
        else:
            a, b, c, e = _FRAME_IDX
            out.append(LeaderFrame(src, v[a], byte_to_heading(v[b]), v[e] * PROGRESS_STEP,
                                   v[c] * CRAB_STEP))
        st.frames_ok += 1

    def _account_gap(self, buf: bytes, start: int, stop: int) -> None:
        """Attribute the bytes ``buf[start:stop]`` that hold no valid frame to drop reasons.

        Each frame start marker with a plausible header is one dropped frame: ``truncated``
        if its declared length runs past ``stop`` (packet end or next valid frame), else
        ``bad_crc`` (known id) or ``unknown_msgid``; its bytes are then skipped. All other
        bytes count as ``garbage_bytes``.
        """
        st = self.stats
        i = start
        while i < stop:
            j = buf.find(_STX, i, stop)
            if j < 0:
                st.garbage_bytes += stop - i
                return
            st.garbage_bytes += j - i
            if j + 3 > stop:  # not even the flags byte left: a frame cut right after it began
                st.truncated += 1
                return
            flags = buf[j + 2]
            if flags & ~_IFLAG_SIGNED:
                st.garbage_bytes += 1
                i = j + 1
                continue
            frame_end = j + _HEADER_LEN + buf[j + 1] + _CRC_LEN + (_SIGNATURE_LEN if flags else 0)
            if j + _HEADER_LEN > stop or frame_end > stop:
                st.truncated += 1
                return
            msgid = buf[j + 7] | buf[j + 8] << 8 | buf[j + 9] << 16
            if msgid in _CRC_EXTRA:
                st.bad_crc += 1
            else:
                st.unknown_msgid += 1
            i = frame_end
