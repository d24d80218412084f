"""What a leader has heard of each follower of its fleet, by system id (pure).

Every range ping a leader hears tells the pinging follower's mode (``RangePing.status``,
MEDUSA_FOLLOWER_MODE; 0 = not reported) and, with a depth plan, its depth (0.25 m steps).
:class:`FollowerRelay` keeps, per follower of the plan (``LeaderCoreConfig.followers``, in
the fleet's order), the last mode reported, the leader's vehicle time [s] of its last ping
heard and the last depth a ping carried with its time (kept while later pings carry none:
its time tells its age). The leader's telemetry relays it to the shore
(:mod:`medusa_onboard.links.gcs.relay_names`). A ping of a system that is not one of the
fleet's followers changes nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

from medusa_onboard.acoustics.messages import RangePing


@dataclass
class HeardFollower:
    """One follower as a leader last heard it (times on the leader's vehicle clock [s])."""

    code: int = 0  # last reported mode (MEDUSA_FOLLOWER_MODE), 0 = none yet
    heard: float | None = None  # time of its last ping heard
    depth: float | None = None  # last depth a ping carried [m, positive down]
    depth_heard: float | None = None  # time of that ping


class FollowerRelay:
    """Per follower id (the fleet's order), what its pings told this leader."""

    def __init__(self, followers: tuple[int, ...]) -> None:
        self.followers: dict[int, HeardFollower] = {i: HeardFollower() for i in followers}

    def on_ping(self, t: float, ping: RangePing) -> None:
        """A ping of ``ping.src`` heard at ``t`` [s, vehicle clock]."""
        f = self.followers.get(ping.src)
        if f is None:
            return
        f.heard = t
        if ping.status:
            f.code = ping.status
        if ping.depth is not None:
            f.depth, f.depth_heard = ping.depth, t
