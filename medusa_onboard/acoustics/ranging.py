"""Time-multiplexed two-way acoustic ranging (paper III-B).

The follower (master) owns the channel: in slot k it pings leader ``leaders[k % n]``; the
addressed leader (responder) starts its reply exactly ``turnaround`` seconds after the
*start* of the ping's reception, with its heading in one byte. The follower computes

    r = c * ((t_rx - t_tx) - turnaround) / 2

from its own transmit-start and receive-start timestamps and dates the range at the
midpoint of the exchange. Two clocks can time the round trip:

* the *modem's own* (EvoLogics S2C: synchronous instant messages stamped in microseconds
  by the modem): the ping leaves at a modem time, the reply arrives stamped on the same
  modem's clock, and the leader's reply is sent at its modem's receive instant plus the
  turnaround in modem time; no host latency enters the range. Used whenever both of the
  pinger's instants are modem times (``t_tx_modem``, ``t_rx_modem``);
* otherwise the *vehicle clock* of the driver's send and receive instants; then a reply
  that left late (a busy host, a half-duplex modem still sending) says how late
  (``RangeReply.late``, the leader driver's own measure) and the follower takes it off:

    r = c * ((t_rx - t_tx) - turnaround - late) / 2

No reply within ``reply_timeout`` is a loss;
a reply that does not match the outstanding ping (source, target, sequence) or arrives
after the timeout is stale and never becomes a range.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from pydantic import Field, model_validator

from medusa_onboard.acoustics.messages import RangePing, RangeReply
from medusa_onboard.common.config import Model


class RangingConfig(Model):
    leaders: tuple[int, ...] = Field((2, 3), min_length=1, description="system ids, ping order")
    slot: float = Field(2.0, gt=0, description="TDMA slot [s]; cycle = slot * len(leaders)")
    turnaround: float = Field(0.4, gt=0, description="leader reply delay after ping rx start [s]")
    reply_timeout: float = Field(1.9, gt=0, description="after ping tx start [s]")
    sound_speed: float = Field(1500.0, ge=1400, le=1600, description="[m/s]")
    max_range: float = Field(500.0, gt=0, description="longer computed ranges are invalid [m]")

    @model_validator(mode="after")
    def _fits(self) -> RangingConfig:
        if self.reply_timeout > self.slot:
            raise ValueError("reply_timeout must not exceed the slot")
        if self.turnaround >= self.reply_timeout:
            raise ValueError("turnaround must be shorter than reply_timeout")
        return self

    @property
    def cycle(self) -> float:
        return self.slot * len(self.leaders)


def two_way_range(t_tx: float, t_rx: float, turnaround: float, sound_speed: float) -> float:
    """Range [m] from ping transmit start and reply receive start [s]."""
    return sound_speed * ((t_rx - t_tx) - turnaround) / 2.0


@dataclass(frozen=True)
class RangeMeasurement:
    leader: int
    range: float  # [m]
    t_mid: float  # midpoint of the exchange [s]: when the range was true
    t_rx: float  # reply reception start [s]
    heading: float  # leader heading piggybacked in the reply [rad]
    crab: float = 0.0  # leader crab angle piggybacked in the reply [rad] (0 if not sent)


@dataclass
class RangingStats:
    requested: int = 0
    ok: int = 0
    timeouts: int = 0
    stale: int = 0
    invalid: int = 0
    per_leader_ok: dict[int, int] = field(default_factory=dict)


@dataclass
class _Pending:
    target: int
    seq: int
    t_sched: float
    t_tx: float | None = None
    t_tx_modem: float | None = None  # the ping's start on our modem's own clock [s]


class RangingMaster:
    """Follower side of the TDMA protocol. Pure: every method takes the time."""

    def __init__(self, cfg: RangingConfig, own_id: int, t_start: float = 0.0) -> None:
        self.cfg = cfg
        self.own_id = own_id
        self.t_start = t_start
        self._slot_index = 0
        self._seq = 0
        self._pending: _Pending | None = None
        self.stats = RangingStats()

    def next_ping_time(self) -> float:
        return self.t_start + self._slot_index * self.cfg.slot

    def poll(self, t: float) -> RangePing | None:
        """Return the ping to send if a slot has begun at or before ``t`` (else None).

        Expires an unanswered ping first. Slots missed entirely (the caller was late by
        more than a slot) are skipped, not sent in a burst.
        """
        self.expire(t)
        if t < self.next_ping_time():
            return None
        missed = int((t - self.next_ping_time()) // self.cfg.slot)
        self._slot_index += missed
        t_slot = self.next_ping_time()
        target = self.cfg.leaders[self._slot_index % len(self.cfg.leaders)]
        self._slot_index += 1
        self._seq = (self._seq + 1) % 256
        self._pending = _Pending(target=target, seq=self._seq, t_sched=t_slot)
        self.stats.requested += 1
        return RangePing(src=self.own_id, target=target, seq=self._seq)

    def on_transmitted(self, seq: int, t_tx: float, t_tx_modem: float | None = None) -> None:
        """The modem started sending the ping ``seq`` at ``t_tx`` [s, vehicle clock] (and
        ``t_tx_modem`` [s] on its own clock, when it has one)."""
        p = self._pending
        if p is not None and p.seq == seq:
            p.t_tx = t_tx
            p.t_tx_modem = t_tx_modem

    def expire(self, t: float) -> None:
        p = self._pending
        t_sent = None if p is None else (p.t_tx if p.t_tx is not None else p.t_sched)
        if p is not None and t - t_sent > self.cfg.reply_timeout:
            self.stats.timeouts += 1
            self._pending = None

    def on_reply(self, t_rx: float, reply: RangeReply, t_rx_modem: float | None = None
                 ) -> RangeMeasurement | None:
        """Turn a reply received (reception start ``t_rx`` [s, vehicle clock]; ``t_rx_modem``
        on our modem's own clock when it has one) into a range, or reject it."""
        p = self._pending
        if (
            p is None
            or p.t_tx is None
            or reply.target != self.own_id
            or reply.src != p.target
            or reply.seq != p.seq
            or t_rx - p.t_tx > self.cfg.reply_timeout
        ):
            self.stats.stale += 1
            return None
        self._pending = None
        delay = self.cfg.turnaround + reply.late
        if p.t_tx_modem is not None and t_rx_modem is not None:  # the modem timed it
            r = two_way_range(p.t_tx_modem, t_rx_modem, delay, self.cfg.sound_speed)
        else:
            r = two_way_range(p.t_tx, t_rx, delay, self.cfg.sound_speed)
        if not (0.0 <= r <= self.cfg.max_range) or math.isnan(r):
            self.stats.invalid += 1
            return None
        self.stats.ok += 1
        self.stats.per_leader_ok[reply.src] = self.stats.per_leader_ok.get(reply.src, 0) + 1
        return RangeMeasurement(
            leader=reply.src, range=r, t_mid=0.5 * (p.t_tx + t_rx), t_rx=t_rx,
            heading=reply.heading, crab=reply.crab,
        )


@dataclass(frozen=True)
class ScheduledReply:
    t_send: float  # when the reply transmission must start [s, vehicle clock]
    target: int
    seq: int
    t_send_modem: float | None = None  # the same on the modem's own clock [s], if it has one

    def lateness(self, t_tx: float, t_tx_modem: float | None = None) -> float:
        """How late [s] a reply that started at ``t_tx`` (``t_tx_modem``) left: on the
        modem's clock when both instants are modem times, else on the vehicle clock."""
        if self.t_send_modem is not None and t_tx_modem is not None:
            return t_tx_modem - self.t_send_modem
        return t_tx - self.t_send


class RangingResponder:
    """Leader side: answer pings addressed to us after the fixed turnaround."""

    def __init__(self, cfg: RangingConfig, own_id: int, masters: Sequence[int] = (1,)) -> None:
        self.cfg = cfg
        self.own_id = own_id
        self.masters = tuple(masters)
        self.pings_answered = 0
        self.pings_ignored = 0

    def on_ping(self, t_rx: float, ping: RangePing, t_rx_modem: float | None = None
                ) -> ScheduledReply | None:
        """The reply to a ping whose reception started at ``t_rx`` [s, vehicle clock]
        (``t_rx_modem`` on the modem's own clock: the reply is then due at that plus the
        turnaround in modem time), or None for a ping not ours to answer."""
        if ping.target != self.own_id or ping.src not in self.masters:
            self.pings_ignored += 1
            return None
        self.pings_answered += 1
        tm = None if t_rx_modem is None else t_rx_modem + self.cfg.turnaround
        return ScheduledReply(t_send=t_rx + self.cfg.turnaround, target=ping.src, seq=ping.seq,
                              t_send_modem=tm)
