"""The follower's ranging under ``ranging.scheme`` ``broadcast`` or ``owtt``: a
:class:`~medusa_onboard.acoustics.schemes.FollowerScheme` behind the interface of
today's :class:`~medusa_onboard.acoustics.ranging.RangingMaster` (``poll``, ``send_time``,
``on_transmitted``, ``on_reply``, ``stats``), so the follower core drives either the
same way; ``tdma`` keeps the RangingMaster itself (byte-identical runs).

On the air (:func:`~medusa_onboard.acoustics.schemes.ping_target`): a ping every leader
answers has ``target_system`` 0, a status frame nobody answers (``owtt``) the follower's
own id; both carry its mode and depth as every ping does. Times [s] on the follower's
clock.
"""

from __future__ import annotations

from collections.abc import Callable

from medusa_onboard.acoustics.messages import LeaderFrame, RangePing
from medusa_onboard.acoustics.owtt_schedule import OwttFollower
from medusa_onboard.acoustics.ranging import RangeMeasurement, RangingStats
from medusa_onboard.acoustics.scheme_config import RangingPlan
from medusa_onboard.acoustics.schemes import (
    BroadcastScheme,
    FollowerScheme,
    PseudoRange,
    ping_target,
)


def follower_scheme(plan: RangingPlan, followers: tuple[int, ...], own_id: int
                    ) -> FollowerScheme:
    """The scheme ``plan.scheme`` names for follower ``own_id`` of ``followers``."""
    if plan.scheme == "broadcast":
        return BroadcastScheme(plan.broadcast, followers, own_id)
    if plan.scheme == "owtt":
        return OwttFollower(plan.with_followers(followers).owtt, own_id)
    raise ValueError(f"scheme {plan.scheme!r}: tdma is the RangingMaster's")


class SchemeRanging:
    """``broadcast`` / ``owtt`` for the follower core (module docstring)."""

    def __init__(self, plan: RangingPlan, followers: tuple[int, ...], own_id: int) -> None:
        self.scheme = follower_scheme(plan, followers, own_id)
        self.stats: RangingStats = self.scheme.exchange.stats  # the two-way exchanges'
        # the scheme's own: the ping left at t_tx; a reply -> a range; a frame -> a pseudo-range
        self.on_transmitted: Callable[..., None] = self.scheme.on_transmitted
        self.on_reply: Callable[..., RangeMeasurement | None] = self.scheme.on_reply
        self.on_frame: Callable[[float, LeaderFrame], PseudoRange | None] = (
            self.scheme.on_frame)

    def set_clock(self, common_offset: float | None) -> None:
        """``owtt``: GNSS time minus the vehicle clock [s] of the last sample (None: not
        known yet), which dates the leaders' frames (:class:`OwttFollower`); a two-way
        scheme needs no common clock."""
        if isinstance(self.scheme, OwttFollower):
            self.scheme.common_offset = common_offset

    def poll(self, t: float) -> RangePing | None:
        """The ping (or status frame) to send at ``t``, or None."""
        p = self.scheme.poll(t)
        if p is None:
            return None
        return RangePing(src=p.src, target=ping_target(p), seq=p.seq)

    def send_time(self, t: float) -> float:
        return t  # at once: the poll came at or after the slot's start

