"""MAVLink ``.tlog`` files: writing and reading (the daemon's logs and the ground station).

``.tlog`` (the QGroundControl / MAVProxy telemetry log): for each frame, an 8-byte
big-endian timestamp [us since the Unix epoch, wall clock], then the raw MAVLink frame.
There is no record length: a reader takes the frame's length from its header (MAVLink 2:
12 + payload length, + 13 when signed; MAVLink 1: 8 + payload length). ``mavlogdump.py``
reads it; the ``medusa`` messages decode with ``--dialect medusa`` once
``python -m medusa_onboard.dialect.install`` has put the dialect where pymavlink looks.

:class:`TlogWriter` appends and buffers: its owner calls :meth:`TlogWriter.flush`
periodically (the daemon and ``medusa-monitor``: at least once a second of wall time).
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from medusa_onboard.dialect import medusa as mavlink

_TS = struct.Struct(">Q")
_V2, _V1 = mavlink.PROTOCOL_MARKER_V2, mavlink.PROTOCOL_MARKER_V1
_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED


def unix_us() -> int:
    """Wall-clock time [us since the Unix epoch]."""
    return time.time_ns() // 1000


def frame_length(buf: bytes | bytearray, i: int = 0) -> int | None:
    """Length of the MAVLink frame starting at ``buf[i]`` from its header, or None if
    ``buf[i]`` is not a start marker or the header is cut short."""
    n = len(buf)
    if i >= n:
        return None
    stx = buf[i]
    if stx == _V2:
        if i + 3 > n:
            return None
        return 12 + buf[i + 1] + (13 if buf[i + 2] & _SIGNED else 0)
    if stx == _V1:
        if i + 2 > n:
            return None
        return 8 + buf[i + 1]
    return None


class AppendFile:
    """An append-only log file (``self._f``): flushed on demand, closed once; a write after
    :meth:`close` is a no-op in the subclasses (this writer, the daemon's CSV logs)."""

    _f: IO | None

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()

    def close(self) -> None:
        """Flush and close (once; later writes are ignored)."""
        f, self._f = self._f, None
        if f is not None:
            f.close()


class TlogWriter(AppendFile):
    """Appends (timestamp, frame) records to a ``.tlog`` file (buffered; see module doc).

    ``clock`` gives the timestamp [us, Unix]; a record's own ``t_us`` overrides it.
    """

    def __init__(self, path: str | Path, clock: Callable[[], int] = unix_us) -> None:
        self.path = Path(path)
        self._clock = clock
        self._f: IO[bytes] | None = self.path.open("ab", buffering=256 * 1024)
        self.frames = 0
        self.bytes = 0

    def write(self, frame: bytes | bytearray, t_us: int | None = None) -> None:
        """Append one record (no-op once closed)."""
        f = self._f
        if f is None or not frame:
            return
        f.write(_TS.pack(self._clock() if t_us is None else t_us))
        f.write(frame)
        self.frames += 1
        self.bytes += 8 + len(frame)




@dataclass
class TlogStats:
    """What :func:`read_tlog` found: ``records`` valid frames, ``malformed`` runs of bytes
    it had to skip to resynchronise (each run counted once), ``skipped_bytes`` their size."""

    records: int = 0
    malformed: int = 0
    skipped_bytes: int = 0


def _valid_frame(mav: mavlink.MAVLink, buf: bytes, i: int) -> int | None:
    """Length of a CRC-valid frame of the dialect at ``buf[i]``, else None."""
    n = frame_length(buf, i)
    if n is None or i + n > len(buf):
        return None
    try:
        msg = mav.decode(bytearray(buf[i : i + n]))
    except Exception:  # bad CRC, unknown id, broken payload
        return None
    if msg is None or isinstance(msg, mavlink.MAVLink_bad_data | mavlink.MAVLink_unknown):
        return None
    return n


def read_tlog(
    source: str | Path | bytes, stats: TlogStats | None = None
) -> Iterator[tuple[int, bytes]]:
    """(timestamp [us], frame) of every valid record of a ``.tlog`` (a path or its bytes).

    A record whose frame is not a CRC-valid frame of the ``medusa`` dialect (which includes
    ``common.xml``) is skipped: the reader then moves one byte on until a timestamp is
    followed by a valid frame again. Each such skip is one ``malformed`` in ``stats``.
    """
    buf = source if isinstance(source, bytes) else Path(source).read_bytes()
    st = stats if stats is not None else TlogStats()
    mav = mavlink.MAVLink(None)
    i, n = 0, len(buf)
    bad_start: int | None = None
    while i + 8 < n:
        length = _valid_frame(mav, buf, i + 8)
        if length is None:
            if bad_start is None:
                bad_start = i
            i += 1
            continue
        if bad_start is not None:
            st.malformed += 1
            st.skipped_bytes += i - bad_start
            bad_start = None
        st.records += 1
        yield _TS.unpack_from(buf, i)[0], bytes(buf[i + 8 : i + 8 + length])
        i += 8 + length
    if bad_start is not None or i < n:
        start = bad_start if bad_start is not None else i
        st.malformed += 1
        st.skipped_bytes += n - start
