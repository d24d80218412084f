"""Field-level pieces shared by both directions of the AT grammar (pure, no I/O).

Numbers are read with strict patterns (``int()`` alone would take ``" 1"``, ``"1_0"``,
``"+1"`` or non-ASCII digits); a binary item's header is split on commas only up to the
field count its keyword states, so the payload after it is taken by its length and may
hold any byte.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

_INT = re.compile(rb"-?[0-9]{1,19}")
_FLOAT = re.compile(rb"-?[0-9]{1,9}(?:\.[0-9]{1,9})?")
_PID = re.compile(rb"p[0-9]{1,3}")
_WORD = re.compile(rb"[a-z]{1,12}")
_PRINTABLE = re.compile(rb"[\x20-\x7e]*")

MAX_HEADER = 96
"""Longest header (keyword and fields before a binary payload) the framers wait for [bytes]."""


class Bad(Exception):
    """Internal: a field did not parse; ``reason`` is the counter's key. Never leaves the
    grammar's public functions."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def to_int(raw: bytes, lo: int, hi: int, what: str) -> int:
    """``raw`` as an integer in ``[lo, hi]``, else :class:`Bad` naming ``what``."""
    if _INT.fullmatch(raw) is None:
        raise Bad(f"bad_{what}")
    value = int(raw)
    if not lo <= value <= hi:
        raise Bad(f"bad_{what}")
    return value


def to_float(raw: bytes, what: str) -> float:
    if _FLOAT.fullmatch(raw) is None:
        raise Bad(f"bad_{what}")
    return float(raw)


def to_word(raw: bytes, what: str) -> str:
    """A lower-case token (``ack``, ``ims``, ``local`` ...)."""
    if _WORD.fullmatch(raw) is None:
        raise Bad(f"bad_{what}")
    return raw.decode("ascii")


def printable(raw: bytes) -> str | None:
    """``raw`` as text when it is printable ASCII, else None."""
    if _PRINTABLE.fullmatch(raw) is None:
        return None
    return raw.decode("ascii")


def fmt_float(value: float) -> str:
    """A velocity as the modem prints it: two decimals [m/s]."""
    return f"{value:.2f}"


US_MAX = 2**63 - 1
"""Largest microsecond count accepted (a signed 64-bit counter)."""
RSSI_RANGE = (-200, 200)
INTEGRITY_MAX = 10**6


@dataclass(frozen=True, slots=True)
class BinaryHead:
    """The header of an item with a binary payload: ``keyword`` (without the comma),
    ``pid`` (``p<n>`` field or None), the stated payload ``length`` [bytes], the other
    header ``fields`` in order, and ``data_start``, the index of the payload's first byte."""

    keyword: bytes
    pid: int | None
    length: int
    fields: tuple[bytes, ...]
    data_start: int


def frame_binary(
    buf: bytes | bytearray, start: int, table: dict[bytes, int], limits: dict[bytes, int]
) -> BinaryHead | str | None | bool:
    """Read the header of a binary item at ``buf[start:]``.

    ``table`` maps a keyword to the number of header fields after it (the length field
    included, an optional leading ``p<pid>`` not counted); ``limits`` to its largest
    payload. Returns ``False`` when ``buf[start:]`` does not start a binary item (a text
    line), ``None`` when more bytes are needed to tell or to finish the header, a reason
    (``str``) when the header is malformed, else the :class:`BinaryHead`.
    """
    longest = max(len(k) for k in table) + 1
    window = bytes(buf[start : start + longest])
    comma = window.find(b",")
    if comma < 0:
        if b"\n" in window or b"\r" in window or len(window) >= longest:
            return False
        return None if any(k.startswith(window) for k in table) else False
    keyword = window[:comma]
    if keyword not in table:
        return False
    pos = start + comma + 1
    want = table[keyword]
    fields: list[bytes] = []
    limit = start + MAX_HEADER
    while len(fields) < want:
        nxt = buf.find(b",", pos, limit)
        stop = nxt if nxt >= 0 else min(len(buf), limit)
        if buf.find(b"\n", pos, stop) >= 0 or buf.find(b"\r", pos, stop) >= 0:
            return "bad_header"
        if nxt < 0:
            return "bad_header" if len(buf) >= limit else None
        fields.append(bytes(buf[pos:nxt]))
        pos = nxt + 1
        if len(fields) == 1 and fields[0][:1] == b"p":
            want += 1
    pid = None
    if fields[0][:1] == b"p":
        if _PID.fullmatch(fields[0]) is None:
            return "bad_pid"
        pid = int(fields[0][1:])
        fields = fields[1:]
    try:
        length = to_int(fields[0], 0, limits[keyword], "length")
    except Bad as bad:
        return bad.reason
    return BinaryHead(keyword, pid, length, tuple(fields[1:]), pos)


def pid_field(pid: int | None) -> bytes:
    """The optional ``p<pid>,`` field as written before the length."""
    return b"" if pid is None else b"p%d," % pid
