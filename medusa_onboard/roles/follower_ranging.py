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

import math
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


def follower_scheme(plan: RangingPlan, followers: tuple[int, ...], own_id: int,
                    lead: float = 0.0) -> FollowerScheme:
    """The scheme ``plan.scheme`` names for follower ``own_id`` of ``followers``; ``lead``
    [s]: its pings asked for that long before their slots (the modem's need)."""
    if plan.scheme == "broadcast":
        return BroadcastScheme(plan.broadcast, followers, own_id, lead=lead)
    if plan.scheme == "owtt":
        return OwttFollower(plan.with_followers(followers).owtt, own_id, lead=lead)
    raise ValueError(f"scheme {plan.scheme!r}: tdma is the RangingMaster's")


class SchemeRanging:
    """``broadcast`` / ``owtt`` for the follower core (module docstring)."""

    def __init__(self, plan: RangingPlan, followers: tuple[int, ...], own_id: int,
                 lead: float = 0.0) -> None:
        """``lead`` [s]: how long before its slot a ping is asked for, so that it leaves
        at the slot's start (:meth:`send_time`) on a modem that needs it ahead (the
        follower core's ``ping_lead``); 0: sent when asked, at the first poll in the slot."""
        if not (math.isfinite(lead) and lead >= 0.0):
            raise ValueError(f"lead must be >= 0 s, got {lead!r}")
        self.scheme = follower_scheme(plan, followers, own_id, lead)
        self.lead = lead
        self._t_slot: float | None = None  # the slot of the ping just given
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
        self._t_slot = p.t_slot
        return RangePing(src=p.src, target=ping_target(p), seq=p.seq)

    def send_time(self, t: float) -> float:
        """When the ping :meth:`poll` just gave at ``t`` must start [s]: ``t`` without a
        lead (the poll came at or after its slot's start), else its slot's start (or
        ``t``, if that has passed)."""
        if self.lead == 0.0 or self._t_slot is None:
            return t
        return max(t, self._t_slot)

