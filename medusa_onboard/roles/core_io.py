"""The narrow event interface between a role core and the shell that drives it.

Both shells (the asyncio daemon and the in-process simulator) feed a core with these
values and carry out what it returns; a core never reads a clock or touches I/O.
Times are seconds on the vehicle's clock (simulated time in SITL), except where a value says
it is on the *common* clock: the time base both leaders share for coordination (simulated
time in SITL; on hardware GNSS time, UTC seconds since the Unix epoch, see
:attr:`NavSample.common_offset`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass(frozen=True)
class NavSample:
    """Navigation sensors of one vehicle.

    heading [rad, NED, clockwise from north], yaw_rate [rad/s], surge speed through water
    [m/s]; position (x north, y east) [m in the mission's local frame] only where the vehicle
    has GNSS *for navigation* (the leaders). The follower never gets a position.

    ``common_offset`` [s]: the common clock minus the vehicle clock, so that ``t +
    common_offset`` is the time on the clock the leaders share (their coordination stamps and
    predictions). 0 where the vehicle clock is itself the common clock (SITL: every vehicle
    runs on the world's simulated time); on hardware the offset of GNSS time (UTC [s since
    the Unix epoch]) measured by the vehicle link, and ``None`` while it is not known yet
    (before the first GNSS time): then a leader does not coordinate.

    ``depth`` [m, positive down, of the pressure sensor]: the vehicle's depth sensor
    reading (the follower's; a surface vehicle has none), ``None`` while there is no valid
    reading (no sensor, or the sensor lost).
    """

    t: float
    heading: float
    yaw_rate: float
    surge: float
    x: float | None = None
    y: float | None = None
    common_offset: float | None = 0.0
    depth: float | None = None


@dataclass(frozen=True)
class Transmission:
    """A frame the core wants on the acoustic channel.

    ``t_send`` [s, vehicle clock] is when the transmission must start; ``t_send_modem``
    [s], when given, the same on the modem's own clock, which a modem with a clock
    honours exactly (a reply due at its ping's modem receive instant plus the turnaround).
    ``build(t_tx, t_tx_modem=None)`` is called by the shell at the moment the modem starts
    sending, with the actual start time (and on the modem's clock, when it has one), and
    returns the frame: so the payload (e.g. the heading byte) is fresh, and the core
    learns the real transmit time of its pings.
    """

    t_send: float
    build: Callable[..., bytes]
    t_send_modem: float | None = None


@dataclass(frozen=True)
class RadioMessage:
    """Leader-to-leader coordination state on the surface radio."""

    src: int
    gamma: float  # centre-path parameter [m]
    t: float  # time of the value on the common clock [s] (see NavSample.common_offset)
    pause_vote: bool = False  # the sender finds the follower lost (LeaderModes.vote)


@dataclass
class TickOutput:
    """What a core asks for after a control tick."""

    cmd_port: float  # thruster command [%]
    cmd_stbd: float  # thruster command [%]
    cmd_vert: float = 0.0  # vertical thruster(s) command [%], positive pushes down (dives)
    acoustic: list[Transmission] = field(default_factory=list)
    radio: list[RadioMessage] = field(default_factory=list)
