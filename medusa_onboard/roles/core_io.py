"""The narrow event interface between a role core and the shell that drives it.

Both shells (the asyncio daemon and the in-process simulator) feed a core with these
values and carry out what it returns; a core never reads a clock or touches I/O.
Times are seconds on the vehicle's clock (simulated time in SITL).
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
    """

    t: float
    heading: float
    yaw_rate: float
    surge: float
    x: float | None = None
    y: float | None = None


@dataclass(frozen=True)
class Transmission:
    """A frame the core wants on the acoustic channel.

    ``t_send`` is when the transmission must start. ``build(t_tx)`` is called by the shell
    at the moment the modem starts sending, with the actual start time, and returns the
    frame: so the payload (e.g. the heading byte) is fresh, and the core learns the
    real transmit time of its pings.
    """

    t_send: float
    build: Callable[[float], bytes]


@dataclass(frozen=True)
class RadioMessage:
    """Leader-to-leader coordination state on the surface radio."""

    src: int
    gamma: float  # centre-path parameter [m]
    t: float  # sender's time of the value [s]


@dataclass
class TickOutput:
    """What a core asks for after a control tick."""

    cmd_port: float  # thruster command [%]
    cmd_stbd: float  # thruster command [%]
    acoustic: list[Transmission] = field(default_factory=list)
    radio: list[RadioMessage] = field(default_factory=list)
