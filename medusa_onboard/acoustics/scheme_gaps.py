"""How long each of K followers waits, at worst, on a ranging scheme (issue 19): the bounds
the modes' timers must exceed.

* :func:`range_gap`: the longest time [s] between two ranges (of either leader) at one
  follower: tdma ``K slot`` (one exchange per own slot), broadcast ``K slot`` (both leaders
  answer the one ping), owtt ``slot + status_slot`` (the leaders' frames stop only for the
  status slot), whatever K.
* :func:`report_gap`: the longest time [s] between two transmissions of one follower that
  the leaders hear (its mode and depth ride on them): tdma and broadcast its ping, every
  ``K slot``; owtt its status, one status slot of K per superframe: ``K T``.

* :func:`leader_period`: the time [s] between two ranges of the same leader at one
  follower (tdma ``2 K slot``, broadcast ``K slot``, owtt ``2 T / status_every``); the plan
  refuses more than :data:`MAX_LEADER_PERIOD`.

Without losses; a lost frame doubles a gap. :data:`GAP_MARGIN` is the least ratio of a
timer to its gap that the plan accepts (:mod:`medusa_onboard.roles.plan`).
"""

from __future__ import annotations

from medusa_onboard.acoustics.owtt_schedule import owtt_period
from medusa_onboard.acoustics.scheme_config import RangingPlan
from medusa_onboard.acoustics.schemes import broadcast_period, tdma_period

GAP_MARGIN = 1.5
"""A timer at least this many of its gaps: one frame lost (2 gaps) may trip it, but no
loss-free schedule does (a timer equal to the gap trips on every range's jitter: tdma at
K = 6, a range every 12 s against lost_after 12 s, was lost before each range)."""

MAX_LEADER_PERIOD = 16.0
"""The longest time [s] between two ranges of the same leader that a mission may plan: the
longest the K x scheme campaign flew without a collision (tdma, K = 4, the joint
estimator); at 24 s (tdma, K = 6) the fleet collided whatever the timers (lost_after 12,
18 and 36 s), so such a plan is refused before any work (benchmarks/README.md, "Fleet
campaign")."""


def leader_period(ranging: RangingPlan, k: int) -> float:
    """The time [s] between two ranges of the same leader at one of ``k`` followers."""
    if ranging.scheme == "owtt":
        return owtt_period(ranging.owtt, k)
    if ranging.scheme == "broadcast":
        return broadcast_period(ranging.broadcast, k)
    return tdma_period(ranging, k)


def range_gap(ranging: RangingPlan, k: int) -> float:
    """The longest time [s] between two ranges at one of ``k`` followers (module doc)."""
    if ranging.scheme == "owtt":
        return ranging.owtt.slot + ranging.owtt.status_slot
    slot = ranging.broadcast.slot if ranging.scheme == "broadcast" else ranging.slot
    return k * slot


def report_gap(ranging: RangingPlan, k: int) -> float:
    """The longest time [s] between two transmissions the leaders hear of one of ``k``
    followers (module doc)."""
    if ranging.scheme == "owtt":
        return k * ranging.owtt.superframe
    slot = ranging.broadcast.slot if ranging.scheme == "broadcast" else ranging.slot
    return k * slot
