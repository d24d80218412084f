"""The EvoLogics S2C AT grammar, both directions, shared by the driver and the emulator.

Pure: no I/O, no asyncio, no clock. Two byte-stream framers (:mod:`.at_framers`,
re-exported here with every item) turn bytes (any split: partial lines, several lines in
one read) into typed items (:mod:`.at_items`):

* :class:`OutputFramer` reads what the MODEM writes (the driver's side): answers
  (``OK``, ``ERROR <reason>``, ``BUSY <reason>``, ``OUT OF CONTEXT``, read values) and
  notifications (``RECVIM``, ``RECVIMS``, ``RECVPBM``, ``RECV``, ``DELIVEREDIM``,
  ``FAILEDIM``, ``CANCELED*``, ``EXPIREDIMS``, the extended ``SENDSTART``, ``SENDEND``,
  ``RECVSTART``, ``RECVEND``, ``RECVFAILED``, ``PHYON``/``PHYOFF``, and the ones only
  recognised: ``BITRATE``, ``SRCLEVEL``, ``RADDR``, ``DROPCNT``, ``STATUS``, ``USBL*``,
  ``RECVSRV``, ``ECLK``, ``RTO``);
* :class:`InputFramer` reads what the HOST writes (the emulator's side): ``AT*SENDIM``,
  ``AT*SENDIMS``, ``AT*SENDPBM``, ``AT*SEND``, ``AT?<key>`` reads, ``AT!<key><value>`` /
  ``AT@<key><value>`` settings, ``ATZ<n>``, ``ATC``/``ATO``/... and the ``+++`` escape.

:func:`format_output` and :func:`format_command` write the same items back; for every item
``parse(format(item)) == item``.

Framing. Modem lines end with ``\\r\\n``. ``RECV*`` notifications and ``AT*SEND*``
commands carry a BINARY payload of the length their header states, which may itself hold
``\\r\\n`` and commas: the header is split on commas only up to its field count and the
payload is read by its length, then the terminator must follow it. A line that does not
parse is counted by reason in ``framer.dropped`` and skipped; the framer resynchronises at
the next line end and never raises. Two modes, as the S2C guide describes them:

* command mode (``ATC``; the "command-only" interface): plain lines as above;
* data mode (``ATO``): bytes are burst data (:class:`RawData`) except the escapes. The
  host sends a command as ``+++AT<command><eol>`` (the time-independent escape) or
  switches to command mode with a bare ``+++`` between two guard times; the modem answers
  and notifies with the back escape ``+++AT<request>:<length>:<body>\\r\\n``, where
  ``<request>`` is the command answered (``?AL``, ``*SENDIM``; empty for a
  notification) and ``<length>`` counts the body's bytes.

Timestamps (ranging depends on them; one place: the functions below). All are integers in
microseconds on the clock of the modem that printed them (``AT?CLOCK`` reads that clock).

* ``RECVIMS``' ``<timestamp>`` is the START of the acoustic reception and ``<duration>``
  its length, so the reception ends at ``timestamp + duration``
  (:func:`reception_start_us`, :func:`reception_end_us`); ``RECVEND`` likewise.
* ``AT*SENDIMS``' ``<usec>`` is the modem time at which the transmission STARTS; the
  ``SENDEND`` of that message (type ``ims``) reports the same instant as its
  ``<timestamp>`` (:func:`transmission_start_us`) and the airtime as ``<duration>``.
* ``AT?T`` answers the one-way propagation time of the last acknowledged exchange [µs].

These readings are the ones all public sources agree with: EvoLogics' own inverted-USBL
example (evins ``fsm_inv_usbl``) ranges as ``(RECVIMS.ts - SENDEND(ims).ts -
answer_delay) / 2`` and its replier answers with ``AT*SENDIMS`` at ``RECVIMS.ts + delay``;
EvoLogics' IMS test script schedules the next ``AT*SENDIMS`` at ``SENDEND.ts + period``
(so the SENDIMS time and the SENDEND stamp are one instant); DSOR's farol pinger
(``interrogation_scheme/PingerNode.cpp``) ranges as ``c ((t_recv - t_send) - slack) / 2``
with ``t_recv`` the RECVIMS timestamp and keeps ``timestamp + duration`` as the last
instant of a reception (so the timestamp is its start).

Sources (facts only, no code taken): the EvoLogics S2C "Underwater Acoustic Devices
Guide" / AT command set 1.7 (section list: data/command mode, guard-time, time-independent
and back escape sequences, ``AT*SENDIM``, ``AT*SENDIMS``, ``RECVIM``, ``RECVIMS``,
``AT?T``, ``AT?CLOCK``, ``AT!CA``, ``AT!L``, ``AT!AL``, ``AT@ZX`` extended notifications,
``ATZn``); EvoLogics/evins ``role_at.erl`` (field order of every notification and
command, the data-mode back escape); EvoLogics/dmac ``parser.h``; Goby3's EvoLogics
driver (notification names, the ``CANCELLED`` spelling); dsor-isr/farol.
"""

from __future__ import annotations

from medusa_onboard.links.modem.evologics import at_commands, at_output
from medusa_onboard.links.modem.evologics.at_framers import (
    ESCAPE,
    MAX_LINE,
    InputFramer,
    OutputFramer,
    parse_command,
    parse_output,
)
from medusa_onboard.links.modem.evologics.at_items import (
    ADDRESS_MAX,
    BURST_MAX_PAYLOAD,
    IM_FLAGS,
    IM_MAX_PAYLOAD,
    AnswerItem,
    BurstReport,
    Busy,
    Command,
    CommandItem,
    Error,
    GuardEscape,
    ImReport,
    Notice,
    NotificationItem,
    Ok,
    OutputItem,
    Phy,
    RawData,
    Read,
    RecvBurst,
    RecvEnd,
    RecvFailed,
    RecvIm,
    RecvIms,
    RecvPbm,
    RecvStart,
    Reset,
    SendBurst,
    SendEnd,
    SendIm,
    SendIms,
    SendPbm,
    SendStart,
    Value,
    Write,
)

__all__ = [
    "ADDRESS_MAX",
    "AnswerItem",
    "BURST_MAX_PAYLOAD",
    "BurstReport",
    "Busy",
    "Command",
    "CommandItem",
    "ESCAPE",
    "Error",
    "GuardEscape",
    "IM_FLAGS",
    "IM_MAX_PAYLOAD",
    "ImReport",
    "InputFramer",
    "MAX_LINE",
    "Notice",
    "NotificationItem",
    "Ok",
    "OutputFramer",
    "OutputItem",
    "Phy",
    "RawData",
    "Read",
    "RecvBurst",
    "RecvEnd",
    "RecvFailed",
    "RecvIm",
    "RecvIms",
    "RecvPbm",
    "RecvStart",
    "Reset",
    "SendBurst",
    "SendEnd",
    "SendIm",
    "SendIms",
    "SendPbm",
    "SendStart",
    "Value",
    "Write",
    "format_command",
    "format_output",
    "is_answer",
    "parse_command",
    "parse_output",
    "reception_end_us",
    "reception_start_us",
    "request_tag",
    "s_to_us",
    "transmission_start_us",
    "us_to_s",
]



# ------------------------------------------------------------------------- timestamps
def reception_start_us(item: RecvIms | RecvEnd) -> int:
    """Modem time the acoustic reception STARTED [µs, the receiving modem's clock]."""
    return item.timestamp_us


def reception_end_us(item: RecvIms | RecvEnd) -> int:
    """Modem time the acoustic reception ended [µs]."""
    return item.timestamp_us + item.duration_us


def transmission_start_us(item: SendEnd) -> int:
    """Modem time the transmission STARTED [µs, the sending modem's clock]; for an IMS
    this equals the ``<usec>`` its ``AT*SENDIMS`` asked for."""
    return item.timestamp_us


def us_to_s(us: int) -> float:
    """Modem microseconds as seconds [s]."""
    return us / 1e6


def s_to_us(seconds: float) -> int:
    """Seconds as whole modem microseconds (rounded) [µs]."""
    return round(seconds * 1e6)


# ------------------------------------------------------------------------- formatting
def request_tag(cmd: CommandItem) -> str:
    """The ``<request>`` the modem echoes in a data-mode answer to ``cmd`` (``?AL``,
    ``!AL``, ``@ZX``, ``*SENDIM``, ``Z``, ``C``...)."""
    if isinstance(cmd, Read):
        return "?" + cmd.key
    if isinstance(cmd, Write):
        return cmd.sigil + cmd.key
    if isinstance(cmd, SendIm | SendIms | SendPbm | SendBurst):
        return at_commands.format_body(cmd)[2:].split(b",", 1)[0].decode("ascii")
    if isinstance(cmd, Reset):
        return "Z"
    if isinstance(cmd, Command):
        return cmd.name
    return ""


def format_command(cmd: CommandItem, *, eol: bytes = b"\n", data_mode: bool = False) -> bytes:
    """``cmd`` as the host writes it: ``[+++]AT...<eol>`` (``+++`` in data mode), a bare
    ``+++`` for :class:`GuardEscape`, raw bytes for :class:`RawData`."""
    body = at_commands.format_body(cmd)
    if isinstance(cmd, GuardEscape | RawData):
        return body
    return (ESCAPE if data_mode else b"") + body + eol


def format_output(item: OutputItem, *, data_mode: bool = False) -> bytes:
    """``item`` as the modem writes it: ``<body>\\r\\n`` in command mode, the back escape
    ``+++AT<request>:<len>:<body>\\r\\n`` in data mode (raw bytes for :class:`RawData`)."""
    body = at_output.format_body(item)
    if isinstance(item, RawData):
        return body
    if not data_mode:
        return body + b"\r\n"
    request = item.request if isinstance(item, Ok | Error | Busy | Value) else ""
    return b"+++AT%s:%d:%s\r\n" % (request.encode("ascii"), len(body), body)


def is_answer(item: OutputItem) -> bool:
    """Whether ``item`` answers a command (rather than notifying)."""
    return isinstance(item, AnswerItem)
