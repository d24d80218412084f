"""Ranging schemes for K followers behind the same leaders: one interface, three schedules.

Every scheme is a pure strategy on the follower's side (every method takes the time
[s, the follower's clock]); a follower's shell polls it for what to send and hands it
what it received:

* :meth:`FollowerScheme.poll` ``(t) -> Ping | None``: a ping (or a status frame) to send
  now; ``Ping.targets`` are the leaders that will answer it (empty: nobody answers);
* :meth:`~FollowerScheme.on_transmitted` ``(seq, t_tx, t_tx_modem)``: when it left;
* :meth:`~FollowerScheme.on_reply` ``(t_rx, RangeReply, t_rx_modem) -> RangeMeasurement``:
  a two-way range (clock-free: both instants on the follower's own clock);
* :meth:`~FollowerScheme.on_frame` ``(t_rx, LeaderFrame) -> PseudoRange``: a one-way
  pseudo-range from a leader's scheduled frame (only ``owtt`` has them).

The schemes (``ranging.scheme`` in a mission; the update period per follower, time
between two ranges of the same leader, is :func:`tdma_period`, :func:`broadcast_period`,
:func:`~medusa_onboard.acoustics.owtt_schedule.owtt_period`):

* ``tdma`` (:class:`TdmaScheme`): the paper's exchanges, one schedule shared by the K
  followers: channel slot ``j`` belongs to follower ``j mod K``, which pings its leaders in
  turn; follower k is today's :class:`~medusa_onboard.acoustics.ranging.RangingMaster`
  with slot ``K slot`` started ``k slot`` late, so K = 1 *is* today's master. Period
  ``n_leaders K slot`` (4K s with the paper's 2 s slots).
* ``broadcast`` (:class:`BroadcastScheme`): follower k pings once in its slot ``j mod K
  = k`` and every leader answers after its own fixed delay (:class:`ReplyTiming`, the
  paper's "broadcast ping with vehicle-dependent delayed replies"). Period ``K slot``.
* ``owtt``: in :mod:`medusa_onboard.acoustics.owtt_schedule` (leaders on a fixed
  schedule on GNSS time; period independent of K).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

from pydantic import Field, model_validator

from medusa_onboard.acoustics.messages import BROADCAST, LeaderFrame, RangeReply
from medusa_onboard.acoustics.ranging import (
    RangeMeasurement,
    RangingConfig,
    RangingMaster,
    RangingStats,
    ScheduledReply,
    two_way_range,
)
from medusa_onboard.common.config import Model


@dataclass(frozen=True)
class Ping:
    """What a follower sends: ``seq`` (0..255) for the leaders in ``targets`` to answer
    (empty: a status frame nobody answers), due at ``t_slot`` [s]. On the air
    (:func:`ping_target`): one target is its id, several are
    :data:`~medusa_onboard.acoustics.messages.BROADCAST` (0), none the sender's own id."""

    src: int
    targets: tuple[int, ...]
    seq: int
    t_slot: float


@dataclass(frozen=True)
class PseudoRange:
    """One-way pseudo-range ``rho = c (t_rx - t_slot)`` [m] = range + c * clock offset."""

    leader: int
    rho: float  # [m]
    t_slot: float  # the frame's transmit instant on GNSS time [s]
    t_rx: float  # its reception start on the follower's clock [s]


def ping_target(ping: Ping) -> int:
    """The ``target_system`` byte of ``ping`` on the air (:class:`Ping`)."""
    if not ping.targets:
        return ping.src
    return ping.targets[0] if len(ping.targets) == 1 else BROADCAST


class FollowerScheme(Protocol):
    def poll(self, t: float) -> Ping | None: ...
    def on_transmitted(self, seq: int, t_tx: float, t_tx_modem: float | None = None
                       ) -> None: ...
    def on_reply(self, t_rx: float, reply: RangeReply, t_rx_modem: float | None = None
                 ) -> RangeMeasurement | None: ...
    def on_frame(self, t_rx: float, frame: LeaderFrame) -> PseudoRange | None: ...


def follower_index(followers: tuple[int, ...], own_id: int) -> int:
    if own_id not in followers:
        raise ValueError(f"follower {own_id} is not in the scheme's followers {followers}")
    return followers.index(own_id)


class ExchangeScheme:
    """A scheme whose pings the leaders answer: its ``exchange`` (a :class:`ReplyExchange`,
    or tdma's :class:`~medusa_onboard.acoustics.ranging.RangingMaster`) times them."""

    exchange: ReplyExchange | RangingMaster

    def on_transmitted(self, seq: int, t_tx: float, t_tx_modem: float | None = None) -> None:
        self.exchange.on_transmitted(seq, t_tx, t_tx_modem)

    def on_reply(self, t_rx: float, reply: RangeReply, t_rx_modem: float | None = None
                 ) -> RangeMeasurement | None:
        return self.exchange.on_reply(t_rx, reply, t_rx_modem)

    def on_frame(self, t_rx: float, frame: LeaderFrame) -> PseudoRange | None:
        return None  # no scheduled leader frames (but in owtt)


class TdmaScheme(ExchangeScheme):
    """``tdma``: follower ``own_id`` of ``followers`` on one schedule shared by all."""

    def __init__(self, cfg: RangingConfig, followers: tuple[int, ...], own_id: int,
                 t_start: float = 0.0, lead: float = 0.0) -> None:
        """``lead`` [s]: :class:`~medusa_onboard.acoustics.ranging.RangingMaster`'s."""
        k = follower_index(followers, own_id)
        mine = cfg.model_copy(update={"slot": cfg.slot * len(followers)})
        self.master = RangingMaster(mine, own_id, t_start + k * cfg.slot, lead)
        self.exchange = self.master
        self.stats = self.master.stats

    def poll(self, t: float) -> Ping | None:
        m = self.master
        ping = m.poll(t)
        if ping is None:
            return None
        return Ping(ping.src, (ping.target,), ping.seq, m.next_ping_time() - m.cfg.slot)


class ReplyTiming(Model):
    """The leaders' fixed reply delays to a ping every one of them answers.

    The reply of leader i starts ``delays[i]`` [s] after the *start* of the ping's
    reception (as the tdma turnaround), so it reaches the follower at
    ``t_tx + 2 r_i / c + delays[i]``. Two replies must not overlap there: since two leaders
    ``baseline`` apart have ``|r_i - r_j| <= baseline`` (triangle inequality), every two
    delays differ by at least ``reply_airtime + 2 baseline / c + guard``. A leader can time
    its reply only once the ping is decoded: each delay is at least ``ping_airtime +
    latency``. Every reply must have started by ``reply_timeout`` after the ping.
    """

    leaders: tuple[int, ...] = Field((2, 3), min_length=1, description="system ids")
    delays: tuple[float, ...] = Field((0.4, 0.75), description="reply delay of each leader "
                                      "after ping rx start [s]")
    ping_airtime: float = Field(0.24, gt=0, description="a ping's airtime [s] (15 bytes "
                                "with the mode at 500 bit/s)")
    reply_airtime: float = Field(0.256, gt=0, description="a reply's airtime [s] (16 bytes "
                                 "with the crab at 500 bit/s)")
    latency: float = Field(0.05, ge=0, description="modem processing latency [s]")
    guard: float = Field(0.05, ge=0, description="kept between two replies [s]")
    baseline: float = Field(13.0, gt=0, description="largest distance between leaders [m]")
    reply_timeout: float = Field(1.2, gt=0, description="a reply must start by then after "
                                 "the ping's tx start [s]")
    sound_speed: float = Field(1500.0, ge=1400, le=1600, description="[m/s]")
    max_range: float = Field(500.0, gt=0, description="longer computed ranges are invalid [m]")

    @model_validator(mode="after")
    def _no_overlap(self) -> ReplyTiming:
        if len(self.delays) != len(self.leaders):
            raise ValueError(f"delays {self.delays}: one per leader {self.leaders}")
        ready = self.ping_airtime + self.latency
        for leader, dl in zip(self.leaders, self.delays, strict=True):
            if dl < ready:
                raise ValueError(f"delay of leader {leader} = {dl} s is shorter than "
                                 f"ping_airtime + latency = {ready:.3f} s")
            if dl >= self.reply_timeout:
                raise ValueError(f"delay of leader {leader} = {dl} s is not below "
                                 f"reply_timeout = {self.reply_timeout} s")
        gap = self.reply_airtime + 2.0 * self.baseline / self.sound_speed + self.guard
        order = sorted(zip(self.delays, self.leaders, strict=True))
        for (d1, l1), (d2, l2) in zip(order, order[1:], strict=False):
            if d2 - d1 < gap:
                raise ValueError(
                    f"delays of leaders {l1} and {l2} ({d1} s, {d2} s) are {d2 - d1:.3f} s "
                    f"apart: their replies may overlap at a follower (need reply_airtime + "
                    f"2 baseline / c + guard = {gap:.3f} s)")
        return self

    def delay_of(self, leader: int) -> float:
        return self.delays[self.leaders.index(leader)]

    def reply_for(self, leader: int, t_rx: float, src: int, seq: int,
                  t_rx_modem: float | None = None) -> ScheduledReply:
        """Leader side: the reply to ping ``seq`` of ``src`` received at ``t_rx``."""
        dl = self.delay_of(leader)
        return ScheduledReply(t_send=t_rx + dl, target=src, seq=seq,
                              t_send_modem=None if t_rx_modem is None else t_rx_modem + dl)


@dataclass
class _Outstanding:
    seq: int
    waiting: set[int]
    t_sched: float
    t_tx: float | None = None
    t_tx_modem: float | None = None


@dataclass
class ReplyExchange:
    """One ping answered by several leaders (:class:`ReplyTiming`), on the follower."""

    timing: ReplyTiming
    own_id: int
    stats: RangingStats = field(default_factory=RangingStats)
    _out: _Outstanding | None = None
    _seq: int = 0

    def start(self, t_sched: float, targets: tuple[int, ...]) -> Ping:
        self._seq = (self._seq + 1) % 256
        if targets:
            self.stats.requested += len(targets)
            self._out = _Outstanding(self._seq, set(targets), t_sched)
        return Ping(self.own_id, targets, self._seq, t_sched)

    def on_transmitted(self, seq: int, t_tx: float, t_tx_modem: float | None = None) -> None:
        o = self._out
        if o is not None and o.seq == seq:
            o.t_tx, o.t_tx_modem = t_tx, t_tx_modem

    def expire(self, t: float) -> None:
        o = self._out
        if o is None:
            return
        t_sent = o.t_sched if o.t_tx is None else o.t_tx
        if t - t_sent > self.timing.reply_timeout:
            self.stats.timeouts += len(o.waiting)
            self._out = None

    def on_reply(self, t_rx: float, reply: RangeReply, t_rx_modem: float | None = None
                 ) -> RangeMeasurement | None:
        o = self._out
        if (o is None or o.t_tx is None or reply.target != self.own_id
                or reply.src not in o.waiting or reply.seq != o.seq
                or t_rx - o.t_tx > self.timing.reply_timeout):
            self.stats.stale += 1
            return None
        o.waiting.discard(reply.src)
        if not o.waiting:
            self._out = None
        delay = self.timing.delay_of(reply.src) + reply.late
        c = self.timing.sound_speed
        if o.t_tx_modem is not None and t_rx_modem is not None:
            r = two_way_range(o.t_tx_modem, t_rx_modem, delay, c)
        else:
            r = two_way_range(o.t_tx, t_rx, delay, c)
        if math.isnan(r) or not 0.0 <= r <= self.timing.max_range:
            self.stats.invalid += 1
            return None
        self.stats.ok += 1
        self.stats.per_leader_ok[reply.src] = self.stats.per_leader_ok.get(reply.src, 0) + 1
        return RangeMeasurement(leader=reply.src, range=r, t_mid=0.5 * (o.t_tx + t_rx),
                                t_rx=t_rx, heading=reply.heading, crab=reply.crab)


class BroadcastConfig(Model):
    timing: ReplyTiming = Field(default_factory=ReplyTiming)
    slot: float = Field(2.0, gt=0, description="one follower's exchange [s]; the channel "
                        "cycle is K slots")

    @model_validator(mode="after")
    def _fits(self) -> BroadcastConfig:
        end = self.timing.reply_timeout + self.timing.reply_airtime
        if end > self.slot:
            raise ValueError(f"slot = {self.slot} s is shorter than reply_timeout + "
                             f"reply_airtime = {end:.3f} s: the last reply would overlap "
                             "the next follower's ping")
        return self


class BroadcastScheme(ExchangeScheme):
    """``broadcast``: follower ``own_id`` pings every ``K slot`` s, ``k slot`` s into the
    cycle; slots missed entirely are skipped, not sent in a burst."""

    def __init__(self, cfg: BroadcastConfig, followers: tuple[int, ...], own_id: int,
                 t_start: float = 0.0, lead: float = 0.0) -> None:
        """``lead`` [s]: a slot's ping is asked for this long before the slot starts
        (:class:`~medusa_onboard.acoustics.ranging.RangingMaster`'s)."""
        self.cfg = cfg
        self.period = cfg.slot * len(followers)
        self.t_first = t_start + follower_index(followers, own_id) * cfg.slot
        self.exchange = ReplyExchange(cfg.timing, own_id)
        self.stats = self.exchange.stats
        self.lead = lead
        self._n = 0  # our next slot's number

    def poll(self, t: float) -> Ping | None:
        self.exchange.expire(t)
        t_ask = t + self.lead
        t_next = self.t_first + self._n * self.period
        if t_ask < t_next:
            return None
        self._n += int((t_ask - t_next) // self.period)  # skip missed slots
        t_slot = self.t_first + self._n * self.period
        self._n += 1
        return self.exchange.start(t_slot, self.cfg.timing.leaders)


def tdma_period(cfg: RangingConfig, k: int) -> float:
    """Time [s] between two ranges of the same leader for each of ``k`` tdma followers."""
    return len(cfg.leaders) * cfg.slot * k


def broadcast_period(cfg: BroadcastConfig, k: int) -> float:
    """The same for ``broadcast``: every leader answers each ping."""
    return cfg.slot * k
