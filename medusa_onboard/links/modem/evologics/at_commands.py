"""What the host writes (commands): parse one command, format one command.

Pure. Commands end with the end-of-line the interface uses (``\\n`` on the Ethernet port,
``\\r`` on the serial port, per the S2C guide's "end-of-line markers"; the parser takes
``\\r``, ``\\n`` or ``\\r\\n``). ``AT*SEND*`` commands carry a binary payload of the stated
length before it; the framing is in :mod:`.at`.
"""

from __future__ import annotations

import re

from medusa_onboard.links.modem.evologics.at_fields import (
    US_MAX,
    Bad,
    BinaryHead,
    pid_field,
    printable,
    to_int,
    to_word,
)
from medusa_onboard.links.modem.evologics.at_items import (
    ADDRESS_MAX,
    BURST_MAX_PAYLOAD,
    IM_FLAGS,
    IM_MAX_PAYLOAD,
    Command,
    CommandItem,
    GuardEscape,
    RawData,
    Read,
    Reset,
    SendBurst,
    SendIm,
    SendIms,
    SendPbm,
    Write,
)

BINARY_FIELDS: dict[bytes, int] = {
    b"AT*SENDIM": 3, b"AT*SENDIMS": 3, b"AT*SENDPBM": 2, b"AT*SEND": 2,
}
"""Header fields after each sending command's keyword, the length field included."""
BINARY_LIMITS: dict[bytes, int] = {
    b"AT*SENDIM": IM_MAX_PAYLOAD, b"AT*SENDIMS": IM_MAX_PAYLOAD,
    b"AT*SENDPBM": IM_MAX_PAYLOAD, b"AT*SEND": BURST_MAX_PAYLOAD,
}
RESET_LEVELS = range(5)
_READ = re.compile(r"AT\?([A-Z&]{1,12})")
_WRITE = re.compile(r"AT([!@])([A-Z]{1,12})([-0-9.]{0,24})")
_PLAIN = re.compile(r"AT(C|O|A|S|N|D|H[01]?|I[0-9]|&[VWF])")
MAX_COMMAND = 128
"""Longest command line without a binary payload [bytes]."""


def build_binary(head: BinaryHead, payload: bytes) -> CommandItem | str:
    """The sending command a framed header and its payload make, or a reason."""
    f = head.fields
    try:
        dst = to_int(f[0], 0, ADDRESS_MAX, "dst")
        if head.keyword == b"AT*SENDIM":
            flag = to_word(f[1], "flag")
            return SendIm(dst, payload, flag, head.pid) if flag in IM_FLAGS else "bad_flag"
        if head.keyword == b"AT*SENDIMS":
            usec = None if f[1] == b"" else to_int(f[1], 0, US_MAX, "usec")
            return SendIms(dst, payload, usec, head.pid)
        if head.keyword == b"AT*SENDPBM":
            return SendPbm(dst, payload, head.pid)
        return SendBurst(dst, payload, head.pid)
    except Bad as bad:
        return bad.reason


def parse_text(line: bytes) -> CommandItem | str:
    """One command line without a payload (no terminator) as an item, or a reason."""
    text = printable(line)
    if text is None:
        return "not_ascii"
    if (m := _READ.fullmatch(text)) is not None:
        return Read(m.group(1))
    if (m := _WRITE.fullmatch(text)) is not None:
        return Write(m.group(2), m.group(3), m.group(1))
    if text.startswith("ATZ"):
        level = text[3:]
        if len(level) == 1 and level.isdigit() and int(level) in RESET_LEVELS:
            return Reset(int(level))
        return "bad_reset"
    if (m := _PLAIN.fullmatch(text)) is not None:
        return Command(m.group(1))
    return "unknown"


def format_body(cmd: CommandItem) -> bytes:
    """One command as the host writes it, without the end-of-line."""
    if isinstance(cmd, SendIm):
        return b"AT*SENDIM,%s%d,%d,%s," % (
            pid_field(cmd.pid), len(cmd.data), cmd.dst, cmd.flag.encode("ascii")
        ) + cmd.data
    if isinstance(cmd, SendIms):
        usec = b"" if cmd.usec is None else b"%d" % cmd.usec
        return b"AT*SENDIMS,%s%d,%d,%s," % (pid_field(cmd.pid), len(cmd.data), cmd.dst, usec
                                           ) + cmd.data
    if isinstance(cmd, SendPbm | SendBurst):
        word = b"AT*SENDPBM" if isinstance(cmd, SendPbm) else b"AT*SEND"
        return b"%s,%s%d,%d," % (word, pid_field(cmd.pid), len(cmd.data), cmd.dst) + cmd.data
    if isinstance(cmd, Read):
        return b"AT?" + cmd.key.encode("ascii")
    if isinstance(cmd, Write):
        return b"AT" + (cmd.sigil + cmd.key + cmd.value).encode("ascii")
    if isinstance(cmd, Reset):
        return b"ATZ%d" % cmd.level
    if isinstance(cmd, Command):
        return b"AT" + cmd.name.encode("ascii")
    if isinstance(cmd, GuardEscape):
        return b"+++"
    if isinstance(cmd, RawData):
        return cmd.data
    raise TypeError(f"not a command item: {type(cmd).__name__}")
