"""What a leader knows of each follower of the fleet: the last mode and depth its pings
carried and when (issue 19: several followers behind the same two leaders).

Every ping heard from a follower (to either leader) tells its mode (the ping's status,
MEDUSA_FOLLOWER_MODE) and, when it dives, its depth [m, positive down]; a ping without a
depth keeps the last one (its time tells its age). A follower never heard has code 0 and
no time. A ping of a system that is not one of the fleet's followers is not recorded. The
leader's telemetry relays each one to the shore
(:mod:`medusa_onboard.links.gcs.relay_names`); its modes
(:class:`~medusa_onboard.roles.leader_modes.LeaderModes`) get one
:class:`~medusa_onboard.roles.leader_modes.FollowerReport` per follower, in the fleet's order.
Pure: time is an argument [s, the leader's core clock].
"""

from __future__ import annotations

from dataclasses import dataclass

from medusa_onboard.acoustics.messages import RangePing
from medusa_onboard.roles.leader_modes import FollowerReport


@dataclass
class Heard:
    """One follower as its pings told it."""

    code: int = 0  # its last reported mode (MEDUSA_FOLLOWER_MODE; 0 = never reported)
    heard: float | None = None  # when a ping of it was last heard [s]
    depth: float | None = None  # its last depth heard on a ping [m, down]
    depth_heard: float | None = None  # when that ping was heard [s]


class HeardFollowers:
    """:class:`Heard` of each of ``followers`` (system ids, the fleet's order); pings of
    other sources are not recorded."""

    def __init__(self, followers: tuple[int, ...]) -> None:
        self.order = tuple(followers)
        self.by_id: dict[int, Heard] = {i: Heard() for i in self.order}

    @property
    def first(self) -> Heard:
        """The first follower's (the only one of a mission without a fleet)."""
        return self.by_id[self.order[0]]

    def on_ping(self, t: float, ping: RangePing) -> None:
        """A ping of ``ping.src`` heard at ``t`` [s]."""
        h = self.by_id.get(ping.src)
        if h is None:
            return
        h.heard = t
        if ping.status:
            h.code = ping.status
        if ping.depth is not None:
            h.depth, h.depth_heard = ping.depth, t

    def reports(self, t: float) -> tuple[FollowerReport, ...]:
        """Each follower's mode code and the time since its last ping [s] (None: never)."""
        return tuple(FollowerReport(i, h.code, None if h.heard is None else t - h.heard)
                     for i, h in self.by_id.items())
