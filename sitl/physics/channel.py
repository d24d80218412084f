"""Simulated acoustic channel: one shared, half-duplex, broadcast medium on simulated time.

Every frame a node transmits may be heard by every other node. For each (frame, receiver)
pair the channel decides, when the frame is sent, where its reception falls in time and
what random fate it has; the physical fates (collision, half duplex) are settled as later
transmissions happen, and the outcome is final once the simulation clock passes the end of
the reception. Times are simulated seconds, positions local NED metres (x north, y east).

Timing of one frame of ``B`` bytes sent by ``src`` at ``t_start`` and heard by ``dst``:

* airtime ``T = 8 B / bit_rate``; propagation delay ``D = |p_dst - p_src| / sound_speed``
  with the transducers' positions (x, y, z) at ``t_start`` (the few millisecond change
  over one flight is ignored; z positive down, 0 for a position given as (x, y); with
  ``dz == 0`` the distance is the 2-D ``hypot(dx, dy)``, bit for bit). With a
  ``sound_speed_profile`` the delay is that of a straight ray
  (:mod:`sitl.physics.sound_speed`: harmonic mean of c over the depths spanned; no
  refraction); ``sound_speed`` stays the nominal speed that sizes the timing noise and
  the outliers below. ``max_range`` applies to the same 3-D distance;
* reception at ``dst`` spans ``[t_rx_start, t_rx_start + T)``, with
  ``t_rx_start = t_start + D + n + o`` (``n``: timing noise, ``o``: multipath extra delay),
  never earlier than ``t_start``; ``t_rx_start`` is what the receiving modem time-stamps;
* the frame is handed to the host at ``t_deliver = t_rx_start + T + processing_latency``.

Range noise and outliers are specified on the *two-way range* that a ranging exchange
measures, ``r = c ((t_rx - t_tx) - turnaround) / 2``, but modelled physically on each frame:

* Gaussian timing noise per frame per receiver, ``sigma_t = range_sigma * sqrt(2) / c``.
  An exchange uses two frames (ping and reply), so ``r`` has noise
  ``c sqrt(2 sigma_t^2) / 2 = range_sigma``.
* A multipath outlier delays one frame at one receiver by ``2 U(outlier_min, outlier_max) / c``
  (the modem locks onto a longer path), which lengthens ``r`` by ``U``: outliers are always
  longer. Each leg is an outlier with ``p_leg = 1 - sqrt(1 - outlier_prob)``, so that an
  exchange holds at least one outlier leg with probability ``outlier_prob`` (both legs, with
  ``p_leg**2``, add both extra lengths). Every lengthened (frame, receiver) pair is recorded
  in :attr:`AcousticChannel.outlier_legs` (ground truth for scoring, never seen by a node).

Losses, per (frame, receiver):

* out of range: beyond ``max_range`` nothing is heard, not even as interference;
* half duplex: a receiver transmitting during any part of the reception loses the frame;
* collision: two receptions overlapping in time at one receiver are both lost there. A frame
  lost for another reason (random, burst) still occupies the receiver and can collide;
* bursts (Gilbert-Elliott, per unordered pair of nodes, advanced by each frame between
  them that is in range): from the good state the link turns bad with probability
  ``burst_prob``, from the bad state it recovers with probability ``1 / burst_mean_frames``;
  frames in the bad state are lost, so a burst lasts ``burst_mean_frames`` frames on average
  and the link is bad a fraction ``pi_b = burst_prob L / (1 + burst_prob L)`` of the frames
  (``L = burst_mean_frames``);
* independent loss with ``loss_prob`` in the good state. The mean loss from these two is
  ``1 - (1 - loss_prob) (1 - pi_b)`` (:attr:`ChannelConfig.mean_loss`). A two-way exchange
  needs two frames, so without bursts it survives with ``(1 - loss_prob)**2``; papers
  quote loss per exchange, and ``exchange_loss`` (when given) sets
  ``loss_prob = 1 - sqrt(1 - exchange_loss)``, so that this share of the exchanges is lost
  to independent losses (bursts, collisions and half duplex come on top). It takes
  precedence over any ``loss_prob`` of the same mission (one inherited through
  ``extends``, or written beside it), so a sweep can set ``channel.exchange_loss`` over a
  mission whose file has a ``loss_prob``; the channel itself reads only ``loss_prob``;
* corruption: with ``corrupt_prob`` a frame is delivered with 1 to ``corrupt_max_bits``
  distinct bits flipped; the receiver's CRC must reject it;
* injected faults (:mod:`sitl.faults`, decided at the frame's start time): during a
  ``loss_burst`` every frame is lost, a ``modem_silent`` node's frames and every frame to
  it are lost (``lost_fault``), a ``link_loss`` loses a frame from or to its target with
  its per-frame probability (decided by the draw that also sizes a corruption, so the
  channel's random stream is the same with or without it; counted in ``lost_fault``), and
  an ``outlier_storm`` replaces ``outlier_prob``.

Each (frame, receiver) pair ends in exactly one counter of :class:`ChannelStats`: out of
range (decided at once), else, when final, the first that applies of half duplex,
collision, injected fault, burst, random loss, corruption, delivered.

Randomness: one ``numpy.random.Generator`` seeded with ``seed``. Every (frame, receiver)
pair, in ascending receiver id order, draws the same fixed block of numbers inside
:meth:`AcousticChannel.transmit` whether or not it is used, so the outcome depends only on
the sequence of transmissions, never on when or how often :meth:`AcousticChannel.poll` runs,
and changing one probability does not reshuffle the draws of the others.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from pydantic import Field, ModelWrapValidatorHandler, field_validator, model_validator

from medusa_onboard.common.config import Model
from sitl.faults import Faults
from sitl.physics.sound_speed import SoundSpeedProfile, check_profile


class ChannelConfig(Model):
    """Acoustic channel parameters (mission level). The defaults give an ideal-ish channel:
    a 500 bit/s modem with propagation, airtime and latency, but no noise and no losses."""

    sound_speed: float = Field(1500.0, gt=0.0, description="speed of sound [m/s]")
    sound_speed_profile: list[tuple[float, float]] | None = Field(
        None, description="[[depth m, c m/s], ...]: c(z) piecewise linear, straight rays "
        "(sitl.physics.sound_speed); none = sound_speed everywhere")
    bit_rate: float = Field(
        500.0, gt=0.0, description="modem bit rate [bit/s]; airtime = 8 * bytes / bit_rate"
    )
    processing_latency: float = Field(
        0.05, ge=0.0, description="delay from end of reception to delivery to the host [s]"
    )
    range_sigma: float = Field(
        0.0, ge=0.0, description="std of the Gaussian noise on a two-way range [m]"
    )
    outlier_prob: float = Field(
        0.0, ge=0.0, le=1.0, description="probability that a two-way range is an outlier"
    )
    outlier_min: float = Field(2.0, ge=0.0, description="least extra range of an outlier [m]")
    outlier_max: float = Field(10.0, ge=0.0, description="largest extra range of an outlier [m]")
    loss_prob: float = Field(
        0.0, ge=0.0, le=1.0, description="independent loss probability per frame per receiver"
        " (replaced when exchange_loss is given)"
    )
    exchange_loss: float | None = Field(
        None, ge=0.0, lt=1.0,
        description="independent loss probability per two-way exchange (two frames); when "
        "given it sets loss_prob = 1 - sqrt(1 - exchange_loss), over any loss_prob of the "
        "mission (also one inherited from an extended file)",
    )
    burst_prob: float = Field(
        0.0, ge=0.0, le=1.0, description="per-frame probability that a link enters a burst"
    )
    burst_mean_frames: float = Field(
        3.0, ge=1.0, description="mean number of frames lost in a burst"
    )
    corrupt_prob: float = Field(
        0.0, ge=0.0, le=1.0, description="probability that a frame arrives with flipped bits"
    )
    corrupt_max_bits: int = Field(
        3, ge=1, le=64, description="a corrupted frame has 1..corrupt_max_bits bits flipped"
    )
    max_range: float = Field(500.0, gt=0.0, description="nothing is heard beyond this [m]")

    @field_validator("sound_speed_profile")
    @classmethod
    def _profile_ok(cls, v: list[tuple[float, float]] | None) -> list[tuple[float, float]] | None:
        if v is not None:
            check_profile(v)
        return v

    @model_validator(mode="wrap")
    @classmethod
    def _exchange_loss_sets_loss_prob(
        cls, data: Any, handler: ModelWrapValidatorHandler[ChannelConfig]
    ) -> ChannelConfig:
        """Validate; with ``exchange_loss`` given, validate again with the per-frame
        ``loss_prob`` it implies in place of the one given (the model is frozen)."""
        cfg = handler(data)
        if cfg.exchange_loss is None or not isinstance(data, Mapping):
            return cfg
        return handler({**data, "loss_prob": frame_loss(cfg.exchange_loss)})

    @model_validator(mode="after")
    def _check_outlier_bounds(self) -> ChannelConfig:
        if self.outlier_max < self.outlier_min:
            raise ValueError(
                f"outlier_max ({self.outlier_max}) must be >= outlier_min ({self.outlier_min})"
            )
        return self

    @property
    def burst_loss(self) -> float:
        """Stationary fraction of frames a link spends in the Gilbert-Elliott bad state."""
        pl = self.burst_prob * self.burst_mean_frames
        return pl / (1.0 + pl)

    @property
    def mean_loss(self) -> float:
        """Mean loss per frame per receiver from bursts and independent losses (excludes
        collisions, half duplex and range): ``1 - (1 - loss_prob) (1 - burst_loss)``."""
        return 1.0 - (1.0 - self.loss_prob) * (1.0 - self.burst_loss)


def frame_loss(exchange_loss: float) -> float:
    """The independent loss per frame per receiver that loses ``exchange_loss`` of the
    two-way exchanges (two frames each, both needed): ``1 - sqrt(1 - exchange_loss)``."""
    return 1.0 - math.sqrt(1.0 - exchange_loss)


@dataclass(frozen=True, slots=True)
class Delivery:
    """A frame handed to the host of node ``dst`` at ``t_deliver`` (simulated s).

    ``t_rx_start`` is the modem's time stamp of the start of reception, including timing
    noise and any multipath delay. ``frame`` may be corrupted (flipped bits).
    """

    t_deliver: float
    dst: int
    src: int
    t_rx_start: float
    frame: bytes


@dataclass(slots=True)
class ChannelStats:
    """Outcome counters. ``sent`` counts frames; every other counter counts (frame, receiver)
    pairs, each pair in exactly one of them once it is final, so
    ``sum(others) + pending == sent * (number of nodes - 1)``. ``corrupted`` frames are
    delivered (with bit errors) but not counted in ``delivered``."""

    sent: int = 0
    delivered: int = 0
    lost_random: int = 0
    lost_burst: int = 0
    collisions: int = 0
    half_duplex: int = 0
    out_of_range: int = 0
    corrupted: int = 0
    lost_fault: int = 0

    def as_dict(self) -> dict[str, int]:
        """The counters by name."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True, slots=True)
class OutlierLeg:
    """A (frame, receiver) pair the channel delayed by multipath: the frame ``src`` started
    sending at ``t_start`` [s] was time-stamped at ``dst`` at ``t_rx_start`` [s], late by
    ``2 excess / c``, so a two-way range over this leg is ``excess`` [m] too long. Recorded
    when the frame is sent, whatever its fate (it may still be lost)."""

    t_start: float
    t_rx_start: float
    src: int
    dst: int
    excess: float


def _xyz(p: tuple[float, ...]) -> tuple[float, float, float]:
    """(x, y, z) of a position given as (x, y) (z = 0) or (x, y, z)."""
    return (p[0], p[1], p[2]) if len(p) > 2 else (p[0], p[1], 0.0)


_LOST_BURST = 1
_LOST_RANDOM = 2
_CORRUPTED = 3
_LOST_FAULT = 4


@dataclass(slots=True)
class _Arrival:
    """One frame on its way into one receiver (mutable while not final)."""

    dst: int
    src: int
    rx_start: float
    rx_end: float
    frame: bytes
    fate: int  # 0 intact, or _LOST_BURST / _LOST_RANDOM / _CORRUPTED / _LOST_FAULT
    collided: bool = False
    half_duplex: bool = False


class AcousticChannel:
    """The shared acoustic medium of one mission (see the module docstring for the model).

    Calls follow simulated time, with one allowance: a transmission may be reported late,
    with a start time up to ``processing_latency`` before the latest ``poll`` time (a
    simulator stepping on a fixed grid sends a frame scheduled between two steps at the next
    step, with its true start time). No reception that such a frame could overlap has been
    finalised yet, since a delivery comes ``processing_latency`` after its reception ends;
    so outcomes never depend on when ``poll`` is called. An earlier start raises ValueError.
    """

    def __init__(self, cfg: ChannelConfig, nodes: Collection[int], seed: int,
                 faults: Faults | None = None) -> None:
        self.cfg = cfg
        self.faults = faults if faults is not None else Faults(())
        self.nodes: tuple[int, ...] = tuple(sorted(set(nodes)))
        if len(self.nodes) < 2:
            raise ValueError("an acoustic channel needs at least two nodes")
        self.stats = ChannelStats()
        self._rng = np.random.default_rng(seed)
        self._sigma_t = cfg.range_sigma * math.sqrt(2.0) / cfg.sound_speed
        self._p_leg = 1.0 - math.sqrt(1.0 - cfg.outlier_prob)
        self._p_recover = 1.0 / cfg.burst_mean_frames
        self._bad: dict[tuple[int, int], bool] = {}
        self._rx_active: dict[int, list[_Arrival]] = {n: [] for n in self.nodes}
        self._tx_active: dict[int, list[tuple[float, float]]] = {n: [] for n in self.nodes}
        self._heap: list[tuple[float, int, _Arrival]] = []
        self._counter = 0
        self._t_floor = -math.inf  # earliest start time transmit() still accepts
        self.outlier_legs: list[OutlierLeg] = []  # ground truth of the multipath outliers
        prof = cfg.sound_speed_profile
        self._profile = None if prof is None else SoundSpeedProfile(prof)

    # ------------------------------------------------------------------ sending
    def airtime(self, n_bytes: int) -> float:
        """Seconds a frame of ``n_bytes`` occupies the channel."""
        return 8.0 * n_bytes / self.cfg.bit_rate

    def transmit(
        self,
        t_start: float,
        src: int,
        frame: bytes,
        positions: Mapping[int, tuple[float, ...]],
        header: int = 0,
    ) -> None:
        """Node src starts sending frame at t_start (simulated s); positions (x, y[, z]) [m,
        NED, z positive down] of all nodes' transducers now. ``header``: the first this
        many bytes are the sending modem's own framing (an emulated modem's,
        :mod:`sitl.emulator.air`): they take no airtime and are never corrupted, so the
        frame draws what its payload alone would. Raises ValueError for an unknown node,
        an empty payload, a missing position or a start time more than processing_latency
        before the latest poll."""
        if src not in self._rx_active:
            raise ValueError(f"unknown source node {src}")
        if len(frame) <= header:
            raise ValueError("cannot transmit an empty frame")
        if t_start < self._t_floor:
            raise ValueError(
                f"transmit at t={t_start} s is too late: receptions ending before "
                f"t={self._t_floor} s are already final"
            )
        missing = [n for n in self.nodes if n not in positions]
        if missing:
            raise ValueError(f"no position for node(s) {missing}")
        xs, ys, zs = _xyz(positions[src])
        cfg = self.cfg
        frame = bytes(frame)
        airtime = self.airtime(len(frame) - header)
        t_end = t_start + airtime
        self._prune(self._t_floor)
        self.stats.sent += 1

        # the sender is deaf while it transmits
        for a in self._rx_active[src]:
            if a.rx_start < t_end and t_start < a.rx_end:
                a.half_duplex = True
        self._tx_active[src].append((t_start, t_end))

        n_bits = 8 * (len(frame) - header)
        k_bits = min(cfg.corrupt_max_bits, n_bits)
        rng = self._rng
        faults = self.faults
        storm = faults.outlier_prob(t_start)
        p_leg = self._p_leg if storm is None else 1.0 - math.sqrt(1.0 - storm)
        cut = faults.all_lost(t_start) or faults.silent(t_start, src)
        link_src = faults.link_loss(t_start, src)
        for dst in self.nodes:
            if dst == src:
                continue
            # fixed block of draws per (frame, receiver), used or not
            u = rng.random(6)
            z = float(rng.standard_normal())
            flip_bits = rng.choice(n_bits, size=k_bits, replace=False)
            xd, yd, zd = _xyz(positions[dst])
            dz = zd - zs
            dist = math.hypot(xd - xs, yd - ys) if dz == 0.0 else math.hypot(xd - xs, yd - ys, dz)
            if dist > cfg.max_range:
                self.stats.out_of_range += 1
                continue
            pair = (src, dst) if src < dst else (dst, src)
            bad = self._bad.get(pair, False)
            bad = u[0] >= self._p_recover if bad else u[0] < cfg.burst_prob
            self._bad[pair] = bad
            extra = excess = 0.0
            if u[2] < p_leg:
                excess = cfg.outlier_min + u[3] * (cfg.outlier_max - cfg.outlier_min)
                extra = 2.0 * excess / cfg.sound_speed
            flight = (dist / cfg.sound_speed if self._profile is None
                      else self._profile.travel_time(dist, zs, zd))
            rx_start = t_start + flight + z * self._sigma_t + extra
            rx_start = max(rx_start, t_start)
            if excess > 0.0:
                self.outlier_legs.append(
                    OutlierLeg(float(t_start), float(rx_start), src, dst, float(excess)))
            if (cut or faults.silent(t_start, dst)
                    or u[5] < max(link_src, faults.link_loss(t_start, dst))):
                fate = _LOST_FAULT
            elif bad:
                fate = _LOST_BURST
            elif u[1] < cfg.loss_prob:
                fate = _LOST_RANDOM
            elif u[4] < cfg.corrupt_prob:
                fate = _CORRUPTED
            else:
                fate = 0
            data = frame
            if fate == _CORRUPTED:
                n_flip = 1 + min(int(u[5] * k_bits), k_bits - 1)
                buf = bytearray(frame)
                for bit in flip_bits[:n_flip]:
                    buf[header + (int(bit) >> 3)] ^= 1 << (int(bit) & 7)
                data = bytes(buf)
            arr = _Arrival(dst, src, rx_start, rx_start + airtime, data, fate)
            for ts, te in self._tx_active[dst]:
                if ts < arr.rx_end and arr.rx_start < te:
                    arr.half_duplex = True
                    break
            for other in self._rx_active[dst]:
                if other.rx_start < arr.rx_end and arr.rx_start < other.rx_end:
                    other.collided = True
                    arr.collided = True
            self._rx_active[dst].append(arr)
            t_deliver = arr.rx_end + cfg.processing_latency
            heapq.heappush(self._heap, (t_deliver, self._counter, arr))
            self._counter += 1

    def _prune(self, t: float) -> None:
        """Forget receptions and transmissions that ended by ``t``: no transmission accepted
        from now on (start >= ``t``) can overlap them."""
        for lst in self._rx_active.values():
            if any(a.rx_end <= t for a in lst):
                lst[:] = [a for a in lst if a.rx_end > t]
        for txs in self._tx_active.values():
            if any(iv[1] <= t for iv in txs):
                txs[:] = [iv for iv in txs if iv[1] > t]

    # ------------------------------------------------------------------ receiving
    def poll(self, t: float) -> list[Delivery]:
        """Deliveries with t_deliver <= t, in time order (ties: order of transmission, then
        receiver id). Frames lost on the way are dropped here and counted in :attr:`stats`."""
        floor = t - self.cfg.processing_latency
        if floor > self._t_floor:
            self._t_floor = floor
        heap = self._heap
        if not heap or heap[0][0] > t:
            return []
        out: list[Delivery] = []
        st = self.stats
        while heap and heap[0][0] <= t:
            t_deliver, _, a = heapq.heappop(heap)
            if a.half_duplex:
                st.half_duplex += 1
            elif a.collided:
                st.collisions += 1
            elif a.fate == _LOST_FAULT:
                st.lost_fault += 1
            elif a.fate == _LOST_BURST:
                st.lost_burst += 1
            elif a.fate == _LOST_RANDOM:
                st.lost_random += 1
            else:
                if a.fate == _CORRUPTED:
                    st.corrupted += 1
                else:
                    st.delivered += 1
                out.append(Delivery(t_deliver, a.dst, a.src, a.rx_start, a.frame))
        return out

    def next_event_time(self) -> float | None:
        """Earliest pending delivery time (the frame may still turn out lost), or None."""
        return self._heap[0][0] if self._heap else None

    @property
    def pending(self) -> int:
        """(frame, receiver) pairs scheduled but not yet final."""
        return len(self._heap)
