"""What the modem writes (answers and notifications): parse one item, format one item.

Pure: bytes in, items out and back. The stream framing around these (line ends, binary
payloads by length, the data-mode ``+++AT...:<len>:`` wrapper) is in :mod:`.at`.
"""

from __future__ import annotations

from medusa_onboard.links.modem.evologics.at_fields import (
    INTEGRITY_MAX,
    RSSI_RANGE,
    US_MAX,
    Bad,
    BinaryHead,
    fmt_float,
    pid_field,
    printable,
    to_float,
    to_int,
    to_word,
)
from medusa_onboard.links.modem.evologics.at_items import (
    ADDRESS_MAX,
    BURST_MAX_PAYLOAD,
    IM_FLAGS,
    IM_MAX_PAYLOAD,
    BurstReport,
    Busy,
    Error,
    ImReport,
    Notice,
    Ok,
    OutputItem,
    Phy,
    RawData,
    RecvBurst,
    RecvEnd,
    RecvFailed,
    RecvIm,
    RecvIms,
    RecvPbm,
    RecvStart,
    SendEnd,
    SendStart,
    Value,
)

BINARY_FIELDS: dict[bytes, int] = {b"RECVIM": 8, b"RECVIMS": 8, b"RECVPBM": 7, b"RECV": 8}
"""Header fields after each binary notification's keyword, the length field included."""
BINARY_LIMITS: dict[bytes, int] = {
    b"RECVIM": IM_MAX_PAYLOAD, b"RECVIMS": IM_MAX_PAYLOAD, b"RECVPBM": IM_MAX_PAYLOAD,
    b"RECV": BURST_MAX_PAYLOAD,
}
IM_REPORTS: dict[str, tuple[str, str]] = {
    "DELIVEREDIM": ("DELIVERED", "IM"), "FAILEDIM": ("FAILED", "IM"),
    "CANCELEDIM": ("CANCELED", "IM"), "CANCELEDIMS": ("CANCELED", "IMS"),
    "CANCELEDPBM": ("CANCELED", "PBM"), "EXPIREDIMS": ("EXPIRED", "IMS"),
    # spelling seen from some firmware versions (Goby's driver accepts both)
    "CANCELLEDIM": ("CANCELED", "IM"), "CANCELLEDIMS": ("CANCELED", "IMS"),
    "CANCELLEDPBM": ("CANCELED", "PBM"),
}
NOTICES = frozenset({
    "BITRATE", "SRCLEVEL", "RADDR", "DROPCNT", "STATUS", "USBLLONG", "USBLANGLES",
    "USBLPHYD", "USBLPHYP", "RECVSRV", "ECLK", "RTO",
})
MAX_VALUE = 200
"""Longest answer line to an ``AT?`` read taken as a :class:`Value` [characters]."""


def _addr(raw: bytes, what: str) -> int:
    return to_int(raw, 0, ADDRESS_MAX, what)


def _us(raw: bytes, what: str) -> int:
    return to_int(raw, 0, US_MAX, what)


def _rssi(raw: bytes) -> int:
    return to_int(raw, RSSI_RANGE[0], RSSI_RANGE[1], "rssi")


def _integrity(raw: bytes) -> int:
    return to_int(raw, 0, INTEGRITY_MAX, "integrity")


def build_binary(head: BinaryHead, payload: bytes) -> OutputItem | str:
    """The notification a framed binary header and its payload make, or a reason."""
    f = head.fields
    try:
        if head.keyword == b"RECVIM":
            flag = to_word(f[2], "flag")
            if flag not in IM_FLAGS:
                return "bad_flag"
            return RecvIm(
                _addr(f[0], "src"), _addr(f[1], "dst"), flag, _us(f[3], "duration"),
                _rssi(f[4]), _integrity(f[5]), to_float(f[6], "velocity"), payload, head.pid,
            )
        if head.keyword == b"RECVIMS":
            return RecvIms(
                _addr(f[0], "src"), _addr(f[1], "dst"), _us(f[2], "timestamp"),
                _us(f[3], "duration"), _rssi(f[4]), _integrity(f[5]),
                to_float(f[6], "velocity"), payload, head.pid,
            )
        if head.keyword == b"RECVPBM":
            return RecvPbm(
                _addr(f[0], "src"), _addr(f[1], "dst"), _us(f[2], "duration"), _rssi(f[3]),
                _integrity(f[4]), to_float(f[5], "velocity"), payload, head.pid,
            )
        return RecvBurst(
            _addr(f[0], "src"), _addr(f[1], "dst"), to_int(f[2], 0, 10**7, "bitrate"),
            _rssi(f[3]), _integrity(f[4]), _us(f[5], "ptime"), to_float(f[6], "velocity"),
            payload, head.pid,
        )
    except Bad as bad:
        return bad.reason


def _fields(parts: list[bytes], n: int, keyword: str) -> list[bytes]:
    if len(parts) != n:
        raise Bad(f"bad_{keyword}")
    return parts


def _notification(keyword: str, parts: list[bytes]) -> OutputItem:
    """A text notification (no binary payload) from its keyword and comma fields."""
    if keyword in IM_REPORTS:
        (dst,) = _fields(parts, 1, keyword)
        event, kind = IM_REPORTS[keyword]
        return ImReport(event, kind, _addr(dst, "dst"))
    if keyword in ("DELIVERED", "FAILED"):
        count, dst = _fields(parts, 2, keyword)
        return BurstReport(keyword, to_int(count, 0, 10**9, "count"), _addr(dst, "dst"))
    if keyword == "SENDSTART":
        dst, kind, dur, delay = _fields(parts, 4, keyword)
        return SendStart(_addr(dst, "dst"), to_word(kind, "type"), _us(dur, "duration"),
                         _us(delay, "delay"))
    if keyword == "SENDEND":
        dst, kind, ts, dur = _fields(parts, 4, keyword)
        return SendEnd(_addr(dst, "dst"), to_word(kind, "type"), _us(ts, "timestamp"),
                       _us(dur, "duration"))
    if keyword == "RECVEND":
        ts, dur, rssi, integrity = _fields(parts, 4, keyword)
        return RecvEnd(_us(ts, "timestamp"), _us(dur, "duration"), _rssi(rssi),
                       _integrity(integrity))
    if keyword == "RECVFAILED":
        vel, rssi, integrity = _fields(parts, 3, keyword)
        return RecvFailed(to_float(vel, "velocity"), _rssi(rssi), _integrity(integrity))
    if keyword in ("RECVSTART", "PHYON", "PHYOFF"):
        _fields(parts, 0, keyword)
        return RecvStart() if keyword == "RECVSTART" else Phy(keyword == "PHYON")
    texts = tuple(printable(p) for p in parts)
    if any(t is None or "," in t for t in texts) or not parts:
        raise Bad(f"bad_{keyword}")
    return Notice(keyword, tuple(t for t in texts if t is not None))


KNOWN_TEXT = frozenset(IM_REPORTS) | NOTICES | {
    "DELIVERED", "FAILED", "SENDSTART", "SENDEND", "RECVEND", "RECVFAILED", "RECVSTART",
    "PHYON", "PHYOFF",
}


def parse_text(line: bytes, request: str = "", expect_value: bool = False) -> OutputItem | str:
    """One complete text line (no terminator) as an item, or the reason it is not one.

    An unrecognised printable line is a :class:`Value` (the answer to a read) only when
    ``expect_value`` (a read is outstanding) or it came tagged with a ``request`` (data
    mode); otherwise it is ``"unknown"``.
    """
    text = printable(line)
    if text is None:
        return "not_ascii"
    if text == "OK":
        return Ok(request)
    for word, cls in (("ERROR", Error), ("BUSY", Busy)):
        if text == word or text.startswith(word + " "):
            return cls(text[len(word) + 1 :], request)
    if text == "OUT OF CONTEXT":
        return Error(text, request)
    keyword, _, rest = text.partition(",")
    if keyword in KNOWN_TEXT:
        parts = [p.encode("ascii") for p in rest.split(",")] if _ else []
        try:
            return _notification(keyword, parts)
        except Bad as bad:
            return bad.reason
    if (expect_value or request) and 0 < len(text) <= MAX_VALUE:
        return Value(text, request)
    return "unknown"


def format_body(item: OutputItem) -> bytes:
    """One item as the modem prints it, without the line terminator."""
    if isinstance(item, Ok):
        return b"OK"
    if isinstance(item, Error | Busy):
        word = b"ERROR" if isinstance(item, Error) else b"BUSY"
        return word + (b" " + item.reason.encode("ascii") if item.reason else b"")
    if isinstance(item, Value):
        return item.text.encode("ascii")
    if isinstance(item, RawData):
        return item.data
    return _format_notification(item)


def _head(keyword: bytes, pid: int | None, data: bytes, *fields: object) -> bytes:
    return b"%s,%s%d,%s," % (
        keyword, pid_field(pid), len(data), ",".join(str(f) for f in fields).encode("ascii")
    ) + data


def _format_notification(item: OutputItem) -> bytes:  # noqa: PLR0911 - one branch per item
    if isinstance(item, RecvIm):
        return _head(b"RECVIM", item.pid, item.data, item.src, item.dst, item.flag,
                     item.duration_us, item.rssi, item.integrity, fmt_float(item.velocity))
    if isinstance(item, RecvIms):
        return _head(b"RECVIMS", item.pid, item.data, item.src, item.dst, item.timestamp_us,
                     item.duration_us, item.rssi, item.integrity, fmt_float(item.velocity))
    if isinstance(item, RecvPbm):
        return _head(b"RECVPBM", item.pid, item.data, item.src, item.dst, item.duration_us,
                     item.rssi, item.integrity, fmt_float(item.velocity))
    if isinstance(item, RecvBurst):
        return _head(b"RECV", item.pid, item.data, item.src, item.dst, item.bitrate, item.rssi,
                     item.integrity, item.ptime_us, fmt_float(item.velocity))
    fields: tuple[object, ...]
    if isinstance(item, ImReport):
        keyword, fields = item.event + item.kind, (item.dst,)
    elif isinstance(item, BurstReport):
        keyword, fields = item.event, (item.count, item.dst)
    elif isinstance(item, SendStart):
        keyword, fields = "SENDSTART", (item.dst, item.kind, item.duration_us, item.delay_us)
    elif isinstance(item, SendEnd):
        keyword, fields = "SENDEND", (item.dst, item.kind, item.timestamp_us, item.duration_us)
    elif isinstance(item, RecvEnd):
        keyword = "RECVEND"
        fields = (item.timestamp_us, item.duration_us, item.rssi, item.integrity)
    elif isinstance(item, RecvFailed):
        keyword, fields = "RECVFAILED", (fmt_float(item.velocity), item.rssi, item.integrity)
    elif isinstance(item, RecvStart):
        keyword, fields = "RECVSTART", ()
    elif isinstance(item, Phy):
        keyword, fields = ("PHYON" if item.on else "PHYOFF"), ()
    elif isinstance(item, Notice):
        keyword, fields = item.keyword, item.fields
    else:
        raise TypeError(f"not a modem output item: {type(item).__name__}")
    return ",".join([keyword, *(str(f) for f in fields)]).encode("ascii")
