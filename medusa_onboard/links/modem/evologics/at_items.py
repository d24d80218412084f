"""The typed items of the EvoLogics S2C AT protocol, both directions (pure data).

Units: every ``*_us`` field is an integer in microseconds, on the clock of the modem that
printed it (see :mod:`.at` for which instant each timestamp is); ``rssi`` [dB re full
scale, negative], ``integrity`` [the modem's 0..n quality figure], ``velocity`` [m/s,
relative, as the modem estimates it], addresses ``0..255`` (255 is broadcast).
Payloads are ``bytes`` and may hold any byte, ``\\r\\n`` and commas included.
"""

from __future__ import annotations

from dataclasses import dataclass

IM_MAX_PAYLOAD = 64
"""Largest instant-message payload (IM, IMS, PBM) the S2C firmware accepts [bytes]."""
BURST_MAX_PAYLOAD = 1024
"""Largest burst (``AT*SEND``/``RECV``) payload a single command carries [bytes]."""
ADDRESS_MAX = 255
IM_FLAGS = ("ack", "noack", "force")
"""``AT*SENDIM`` delivery flag: ``ack`` asks for DELIVEREDIM/FAILEDIM, ``noack`` does
not, ``force`` sends even while a burst connection is being held."""


# --------------------------------------------------------------- host -> modem (commands)
@dataclass(frozen=True, slots=True)
class SendIm:
    """``AT*SENDIM,[p<pid>,]<len>,<dst>,<flag>,<data>``: an instant message now."""

    dst: int
    data: bytes
    flag: str = "noack"
    pid: int | None = None


@dataclass(frozen=True, slots=True)
class SendIms:
    """``AT*SENDIMS,[p<pid>,]<len>,<dst>,[<usec>],<data>``: a synchronous instant message
    that starts at modem time ``usec`` [µs]; ``usec=None`` (empty field) sends now."""

    dst: int
    data: bytes
    usec: int | None = None
    pid: int | None = None


@dataclass(frozen=True, slots=True)
class SendPbm:
    """``AT*SENDPBM,[p<pid>,]<len>,<dst>,<data>``: a piggy-back message."""

    dst: int
    data: bytes
    pid: int | None = None


@dataclass(frozen=True, slots=True)
class SendBurst:
    """``AT*SEND,[p<pid>,]<len>,<dst>,<data>``: burst data over an acoustic connection."""

    dst: int
    data: bytes
    pid: int | None = None


@dataclass(frozen=True, slots=True)
class Read:
    """``AT?<key>``: read a setting or a status (``AL`` local address, ``CA`` sound speed,
    ``L`` source level, ``T`` propagation time, ``CLOCK`` the modem clock, ``ZX`` extended
    notifications, ...). The answer is a :class:`Value` line."""

    key: str


@dataclass(frozen=True, slots=True)
class Write:
    """``AT!<key><value>`` (``sigil="!"``, a setting) or ``AT@<key><value>`` (``"@"``, a
    data-stream setting such as ``ZX`` extended notifications). Answer: ``OK``."""

    key: str
    value: str
    sigil: str = "!"


@dataclass(frozen=True, slots=True)
class Reset:
    """``ATZ<level>``: the manual's reset levels 0..4 (0 resets the device; the others
    drop burst data and/or queued instant messages as the manual numbers them)."""

    level: int


@dataclass(frozen=True, slots=True)
class Command:
    """Any other plain command, by its name after ``AT``: ``C`` (command mode), ``O``
    (data mode), ``H0``/``H1``, ``A``, ``S``, ``N``, ``D``, ``I0``..``I9``, ``&V``,
    ``&W``, ``&F``."""

    name: str


@dataclass(frozen=True, slots=True)
class GuardEscape:
    """The bare ``+++`` between two guard times (data mode): switch to command mode."""


# ----------------------------------------------------------------- modem -> host: answers
@dataclass(frozen=True, slots=True)
class Ok:
    """``OK``. ``request`` is the command echoed in data mode (``+++AT<request>:...``),
    ``""`` in command mode."""

    request: str = ""


@dataclass(frozen=True, slots=True)
class Error:
    """``ERROR <reason>`` (``WRONG FORMAT``, ``NOT ACCEPTED``, ``OUT OF CONTEXT``, ...);
    a bare ``OUT OF CONTEXT`` line parses as ``Error("OUT OF CONTEXT")``."""

    reason: str
    request: str = ""

    @property
    def out_of_context(self) -> bool:
        return self.reason == "OUT OF CONTEXT"


@dataclass(frozen=True, slots=True)
class Busy:
    """``BUSY <reason>`` (``BACKOFF STATE``, ``DELIVERING``, ...): try again later."""

    reason: str
    request: str = ""


@dataclass(frozen=True, slots=True)
class Value:
    """The answer to an ``AT?`` read: one printable ASCII line (e.g. ``1500``)."""

    text: str
    request: str = ""


# ------------------------------------------------------------ modem -> host: notifications
@dataclass(frozen=True, slots=True)
class RecvIm:
    """``RECVIM,[p<pid>,]<len>,<src>,<dst>,<flag>,<duration>,<rssi>,<integrity>,
    <velocity>,<data>``: an instant message was received."""

    src: int
    dst: int
    flag: str
    duration_us: int
    rssi: int
    integrity: int
    velocity: float
    data: bytes
    pid: int | None = None


@dataclass(frozen=True, slots=True)
class RecvIms:
    """``RECVIMS,[p<pid>,]<len>,<src>,<dst>,<timestamp>,<duration>,<rssi>,<integrity>,
    <velocity>,<data>``: a synchronous instant message, stamped on the modem clock."""

    src: int
    dst: int
    timestamp_us: int
    duration_us: int
    rssi: int
    integrity: int
    velocity: float
    data: bytes
    pid: int | None = None


@dataclass(frozen=True, slots=True)
class RecvPbm:
    """``RECVPBM,[p<pid>,]<len>,<src>,<dst>,<duration>,<rssi>,<integrity>,<velocity>,
    <data>``: a piggy-back message."""

    src: int
    dst: int
    duration_us: int
    rssi: int
    integrity: int
    velocity: float
    data: bytes
    pid: int | None = None


@dataclass(frozen=True, slots=True)
class RecvBurst:
    """``RECV,[p<pid>,]<len>,<src>,<dst>,<bitrate>,<rssi>,<integrity>,<ptime>,<velocity>,
    <data>``: burst data (``bitrate`` [bit/s], ``ptime_us`` propagation time [µs])."""

    src: int
    dst: int
    bitrate: int
    rssi: int
    integrity: int
    ptime_us: int
    velocity: float
    data: bytes
    pid: int | None = None


@dataclass(frozen=True, slots=True)
class ImReport:
    """``<event><kind>,<dst>``: ``DELIVEREDIM``, ``FAILEDIM``, ``CANCELEDIM``,
    ``CANCELEDIMS``, ``CANCELEDPBM``, ``EXPIREDIMS`` (an IMS whose time had passed)."""

    event: str
    kind: str
    dst: int


@dataclass(frozen=True, slots=True)
class BurstReport:
    """``DELIVERED,<count>,<dst>`` / ``FAILED,<count>,<dst>``: burst data delivery [bytes]."""

    event: str
    count: int
    dst: int


@dataclass(frozen=True, slots=True)
class SendStart:
    """``SENDSTART,<dst>,<type>,<duration>,<delay>`` (extended notification): a
    transmission of ``type`` (``im``, ``ims``, ``pbm``, ...) is starting."""

    dst: int
    kind: str
    duration_us: int
    delay_us: int


@dataclass(frozen=True, slots=True)
class SendEnd:
    """``SENDEND,<dst>,<type>,<timestamp>,<duration>`` (extended notification)."""

    dst: int
    kind: str
    timestamp_us: int
    duration_us: int


@dataclass(frozen=True, slots=True)
class RecvStart:
    """``RECVSTART`` (extended notification): the modem detected a signal."""


@dataclass(frozen=True, slots=True)
class RecvEnd:
    """``RECVEND,<timestamp>,<duration>,<rssi>,<integrity>`` (extended notification)."""

    timestamp_us: int
    duration_us: int
    rssi: int
    integrity: int


@dataclass(frozen=True, slots=True)
class RecvFailed:
    """``RECVFAILED,<velocity>,<rssi>,<integrity>``: a signal that did not decode."""

    velocity: float
    rssi: int
    integrity: int


@dataclass(frozen=True, slots=True)
class Phy:
    """``PHYON`` / ``PHYOFF``: the physical layer switched on or off."""

    on: bool


@dataclass(frozen=True, slots=True)
class Notice:
    """A notification recognised but not interpreted, kept as its comma fields:
    ``BITRATE``, ``SRCLEVEL``, ``RADDR``, ``DROPCNT``, ``STATUS``, ``USBLLONG``,
    ``USBLANGLES``, ``USBLPHYD``, ``USBLPHYP``, ``RECVSRV``, ``ECLK``, ``RTO``."""

    keyword: str
    fields: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class RawData:
    """Data mode: bytes outside any escape sequence (burst data, either direction)."""

    data: bytes


CommandItem = (
    SendIm | SendIms | SendPbm | SendBurst | Read | Write | Reset | Command | GuardEscape
    | RawData
)
"""What the host writes to the modem."""
AnswerItem = Ok | Error | Busy | Value
NotificationItem = (
    RecvIm | RecvIms | RecvPbm | RecvBurst | ImReport | BurstReport | SendStart | SendEnd
    | RecvStart | RecvEnd | RecvFailed | Phy | Notice
)
OutputItem = AnswerItem | NotificationItem | RawData
"""What the modem writes to the host."""
