"""``owtt``: the leaders broadcast on a fixed schedule on GNSS time; the followers listen.

The schedule is a repeated *superframe* of ``status_every`` leader slots of ``slot`` [s]
(the leaders in turn, leader ``leaders[n mod n_leaders]`` in global leader slot ``n``),
then one status slot of ``status_slot`` [s] that belongs to follower ``followers[q mod K]``
in superframe ``q``. Slot ``n`` starts at

    t_n = epoch + (n div status_every) T + (n mod status_every) slot,
    T = status_every slot + status_slot,

on GNSS time (the leaders' clocks). A leader sends its frame exactly at ``t_n``
(:class:`~medusa_onboard.acoustics.schemes.LeaderFrame` carries ``n``, which dates it); a
follower, whose clock was set at the surface and has drifted since, measures the
pseudo-range ``rho = c (t_rx_local - t_n)`` = range + ``c`` * (its clock offset) and never
transmits, except in its own status slot: its status (for the shore and the leaders'
pause vote), which every ``two_way_every``-th time is a ping both leaders answer after
their own delays (:class:`~medusa_onboard.acoustics.schemes.ReplyTiming`): two two-way
ranges, clock-free, that calibrate the clock offset.

Update period per follower (:func:`owtt_period`): ``n_leaders T / status_every`` between
two frames of the same leader, whatever K: the status slot is one per superframe,
shared round robin, so more followers only space each one's status (and two-way)
exchanges further apart (:func:`two_way_period`: ``K T two_way_every``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pydantic import Field, model_validator

from medusa_onboard.acoustics.messages import SLOT_WRAP
from medusa_onboard.acoustics.schemes import (
    ExchangeScheme,
    LeaderFrame,
    Ping,
    PseudoRange,
    ReplyExchange,
    ReplyTiming,
    follower_index,
)
from medusa_onboard.common.config import Model

_EPS = 1e-9  # [slots]: an instant on a slot's start is that slot's


class OwttConfig(Model):
    timing: ReplyTiming = Field(default_factory=ReplyTiming)
    followers: tuple[int, ...] = Field((1,), min_length=1, description="system ids, status "
                                       "slot order")
    slot: float = Field(1.0, gt=0, description="a leader frame's slot [s]")
    frame_airtime: float = Field(0.3, gt=0, description="a leader frame's airtime [s]")
    status_every: int = Field(10, ge=1, description="leader slots per status slot")
    status_slot: float = Field(1.5, gt=0, description="a follower's status slot [s]")
    two_way_every: int = Field(0, ge=0, description="every n-th status of a follower is a "
                               "two-way ping (0: never)")
    epoch: float = Field(0.0, description="GNSS time of leader slot 0 [s]")
    max_clock_offset: float = Field(0.1, gt=0, description="pseudo-ranges implying a larger "
                                    "clock offset are invalid [s]")

    @model_validator(mode="after")
    def _fits(self) -> OwttConfig:
        t = self.timing
        flight = t.max_range / t.sound_speed
        if self.frame_airtime + flight > self.slot:
            raise ValueError(f"slot = {self.slot} s is shorter than frame_airtime + "
                             f"max_range / c = {self.frame_airtime + flight:.3f} s")
        if self.two_way_every and t.reply_timeout + t.reply_airtime > self.status_slot:
            raise ValueError(f"status_slot = {self.status_slot} s cannot hold a two-way "
                             f"exchange (reply_timeout + reply_airtime = "
                             f"{t.reply_timeout + t.reply_airtime:.3f} s)")
        return self

    @property
    def superframe(self) -> float:
        return self.status_every * self.slot + self.status_slot

    def leader_of(self, n: int) -> int:
        return self.timing.leaders[n % len(self.timing.leaders)]

    def leader_slot_time(self, n: int) -> float:
        q, j = divmod(n, self.status_every)
        return self.epoch + q * self.superframe + j * self.slot

    def next_leader_slot(self, t: float, leader: int) -> tuple[int, float]:
        """Leader side: the first slot ``n`` of ``leader`` starting at or after ``t`` [s,
        GNSS time], and its start."""
        if leader not in self.timing.leaders:
            raise ValueError(f"{leader} is not a leader of {self.timing.leaders}")
        q = math.floor((t - self.epoch) / self.superframe)
        j = max(0, math.ceil((t - self.epoch - q * self.superframe) / self.slot - _EPS))
        if j >= self.status_every:
            q, j = q + 1, 0
        n = q * self.status_every + j
        while self.leader_of(n) != leader:
            n += 1
        return n, self.leader_slot_time(n)

    def unwrap(self, slot: int, t: float) -> int:
        """The slot number whose 16-bit value on the air is ``slot`` (modulo
        :data:`~medusa_onboard.acoustics.messages.SLOT_WRAP`) that started nearest before
        ``t`` [s, a clock within half a wrap of GNSS time: 9 hours at 1 s slots]."""
        n_t = math.floor((t - self.epoch) / self.superframe) * self.status_every
        k = round((n_t - slot) / SLOT_WRAP)
        return slot + k * SLOT_WRAP

    def status_slot_time(self, q: int) -> float:
        return self.epoch + q * self.superframe + self.status_every * self.slot

    def next_status_slot(self, t: float, follower: int) -> tuple[int, float]:
        """The first status slot ``q`` of ``follower`` starting at or after ``t``."""
        k, big_k = follower_index(self.followers, follower), len(self.followers)
        q = math.ceil((t - self.status_slot_time(0)) / self.superframe - _EPS)
        q += (k - q) % big_k
        return q, self.status_slot_time(q)


def owtt_period(cfg: OwttConfig, k: int) -> float:
    """Mean time [s] between two frames of the same leader at each of ``k`` followers:
    independent of ``k`` (the argument is kept for the other schemes' signature)."""
    if k < 1:
        raise ValueError(f"k = {k} followers")
    return len(cfg.timing.leaders) * cfg.superframe / cfg.status_every


def two_way_period(cfg: OwttConfig, k: int) -> float:
    """Time [s] between two two-way exchanges of one of ``k`` followers (inf: none)."""
    return math.inf if cfg.two_way_every == 0 else k * cfg.superframe * cfg.two_way_every


@dataclass
class OwttStats:
    frames: int = 0  # leader frames turned into pseudo-ranges
    frames_invalid: int = 0  # wrong leader for the slot, or an impossible pseudo-range
    frames_no_clock: int = 0  # heard before the follower's clock was set (no GNSS time yet)
    statuses: int = 0  # status frames sent (two-way pings included)


class OwttFollower(ExchangeScheme):
    """Follower side of ``owtt``; ``t`` is the vehicle clock [s] and the schedule's
    instants are GNSS time.

    ``common_offset`` [s]: GNSS time minus the vehicle clock, as the vehicle link last
    measured it (:attr:`~medusa_onboard.roles.core_io.NavSample.common_offset`): the
    follower's clock ``t + common_offset`` is GNSS time set at the surface, drifting since
    the dive (the offset the estimator follows). 0 in SITL (the vehicle clock is the
    world's time); ``None`` until the vehicle link had a GNSS time: then no frame can be
    dated (each is counted, ``frames_no_clock``) and no status slot found (none is sent).
    """

    def __init__(self, cfg: OwttConfig, own_id: int, t_start: float = 0.0,
                 lead: float = 0.0) -> None:
        """``lead`` [s]: a status slot's frame is asked for this long before the slot
        starts (:class:`~medusa_onboard.acoustics.ranging.RangingMaster`'s)."""
        self.cfg = cfg
        self.lead = lead
        self.own_id = own_id
        self.exchange = ReplyExchange(cfg.timing, own_id)
        self.stats = OwttStats()
        self.common_offset: float | None = 0.0
        self._t_start = t_start  # [s, vehicle clock]: no status slot before it
        self._q: int | None = None  # our next status slot, found once the clock is set

    def poll(self, t: float) -> Ping | None:
        """The status frame (or two-way ping) to send once our status slot has begun
        (``t`` [s, vehicle clock])."""
        self.exchange.expire(t)
        off = self.common_offset
        if off is None:
            return None
        cfg = self.cfg
        tc = t + off + self.lead  # on our clock (GNSS time as set at the surface), ahead
        if self._q is None:
            self._q, _ = cfg.next_status_slot(self._t_start + off, self.own_id)
        if tc < cfg.status_slot_time(self._q):
            return None
        big_k = len(cfg.followers)
        q_next, t_next = cfg.next_status_slot(tc, self.own_id)
        # the latest of our slots at or before tc: slots missed entirely are skipped
        q = max(self._q, q_next if t_next <= tc else q_next - big_k)
        t_slot = cfg.status_slot_time(q)
        self._q = q + big_k
        rnd = q // big_k
        two_way = cfg.two_way_every > 0 and rnd % cfg.two_way_every == 0
        self.stats.statuses += 1
        return self.exchange.start(t_slot - off, cfg.timing.leaders if two_way else ())

    def on_frame(self, t_rx: float, frame: LeaderFrame) -> PseudoRange | None:
        """A leader frame whose reception started at ``t_rx`` [s, vehicle clock] (its slot
        number as on the air, 16 bits: resolved on our clock); the pseudo-range's
        ``t_rx`` is on the vehicle clock, its ``t_slot`` GNSS time."""
        off = self.common_offset
        if off is None:
            self.stats.frames_no_clock += 1
            return None
        cfg = self.cfg
        tc = t_rx + off
        n = cfg.unwrap(frame.slot, tc)
        t_slot = cfg.leader_slot_time(n)
        c = cfg.timing.sound_speed
        rho = c * (tc - t_slot)
        slack = c * cfg.max_clock_offset
        if (n < 0 or cfg.leader_of(n) != frame.src
                or not -slack <= rho <= cfg.timing.max_range + slack):
            self.stats.frames_invalid += 1
            return None
        self.stats.frames += 1
        return PseudoRange(leader=frame.src, rho=rho, t_slot=t_slot, t_rx=t_rx)
