"""Simulated acoustic channel: timing, range noise, outliers, losses, collisions, determinism."""

from __future__ import annotations

import math
import statistics
import tomllib
from pathlib import Path

import pytest
from pydantic import ValidationError

from medusa_onboard.acoustics.messages import AcousticCodec, RangeReply
from sitl.faults import Fault, Faults
from sitl.mission import load_mission, mission_from_tables
from sitl.physics.channel import AcousticChannel, ChannelConfig, Delivery

HARSH = Path(__file__).resolve().parents[1] / "configs" / "missions" / "harsh.toml"

C = 1500.0
FRAME = bytes(range(1, 16))  # 15 bytes: 0.24 s of airtime at the default 500 bit/s
AIRTIME = 8 * 15 / ChannelConfig().bit_rate
TURNAROUND = 1.0  # s, leader's fixed reply delay after the ping's time stamp


def _two_way_ranges(cfg: ChannelConfig, n: int, dist: float, seed: int = 1) -> list[float]:
    """Range errors of n ping/reply exchanges between two static nodes ``dist`` apart."""
    ch = AcousticChannel(cfg, [1, 2], seed=seed)
    pos = {1: (0.0, 0.0), 2: (dist * 0.6, dist * 0.8)}
    errors = []
    for k in range(n):
        t_tx = 10.0 * k
        ch.transmit(t_tx, 1, FRAME, pos)
        (ping,) = ch.poll(ch.next_event_time())
        ch.transmit(ping.t_rx_start + TURNAROUND, 2, FRAME, pos)  # after ping.t_deliver
        (reply,) = ch.poll(ch.next_event_time())
        r = C * ((reply.t_rx_start - t_tx) - TURNAROUND) / 2.0
        errors.append(r - dist)
    return errors


# ---------------------------------------------------------------- timing


def test_delivery_time_is_propagation_plus_airtime_plus_latency() -> None:
    ch = AcousticChannel(ChannelConfig(), [1, 2], seed=0)
    ch.transmit(100.0, 1, FRAME, {1: (0.0, 0.0), 2: (9.0, 12.0)})  # 15 m apart
    t_deliver = 100.0 + 15.0 / C + AIRTIME + 0.05
    assert ch.next_event_time() == pytest.approx(t_deliver, abs=1e-12)
    assert ch.poll(t_deliver - 1e-6) == []
    (d,) = ch.poll(t_deliver)
    assert (d.dst, d.src, d.frame) == (2, 1, FRAME)
    assert d.t_rx_start == pytest.approx(100.0 + 0.01, abs=1e-12)
    assert d.t_deliver == pytest.approx(t_deliver, abs=1e-12)
    assert ch.next_event_time() is None
    assert ch.stats.delivered == 1 and ch.stats.sent == 1


def test_airtime_follows_bit_rate() -> None:
    ch = AcousticChannel(ChannelConfig(bit_rate=300.0, processing_latency=0.0), [1, 2], 0)
    assert ch.airtime(15) == pytest.approx(0.4)  # REFERENCE.md: 15 bytes at 300 bit/s
    ch.transmit(0.0, 1, FRAME, {1: (0.0, 0.0), 2: (0.0, 0.0)})
    assert ch.next_event_time() == pytest.approx(0.4)


def test_broadcast_reaches_every_other_node_in_time_order() -> None:
    ch = AcousticChannel(ChannelConfig(), [1, 2, 3], seed=0)
    ch.transmit(0.0, 1, FRAME, {1: (0.0, 0.0), 2: (300.0, 0.0), 3: (0.0, -30.0)})
    ds = ch.poll(10.0)
    assert [d.dst for d in ds] == [3, 2]
    assert ds[0].t_rx_start == pytest.approx(0.02) and ds[1].t_rx_start == pytest.approx(0.2)


# ---------------------------------------------------------------- range noise and outliers


def test_two_way_range_without_noise_is_exact() -> None:
    errors = _two_way_ranges(ChannelConfig(), 20, dist=13.0)
    assert max(abs(e) for e in errors) < 1e-6


def test_two_way_range_noise_has_the_configured_sigma() -> None:
    n = 3000
    errors = _two_way_ranges(ChannelConfig(range_sigma=0.2), n, dist=13.0)
    assert abs(statistics.fmean(errors)) < 4 * 0.2 / math.sqrt(n)
    assert statistics.stdev(errors) == pytest.approx(0.2, rel=4 / math.sqrt(2 * n))


def test_outliers_are_always_longer_and_occur_at_the_configured_rate() -> None:
    n = 3000
    cfg = ChannelConfig(outlier_prob=0.2, outlier_min=2.0, outlier_max=10.0)
    errors = _two_way_ranges(cfg, n, dist=13.0)
    outliers = [e for e in errors if abs(e) > 1e-6]  # 1e-6: float round-off at t ~ 3e4 s
    assert all(2.0 - 1e-6 <= e <= 20.0 + 1e-6 for e in outliers)  # one leg: U(2,10); both: sum
    assert max(outliers) > 9.0
    rate = len(outliers) / n
    assert rate == pytest.approx(0.2, abs=4 * math.sqrt(0.2 * 0.8 / n))


def test_every_outlier_leg_is_recorded_with_its_excess() -> None:
    """The record of lengthened (frame, receiver) pairs is the ground truth of the outlier
    metrics: its excesses add up to each exchange's range error, leg by leg."""
    cfg = ChannelConfig(outlier_prob=0.3, outlier_min=2.0, outlier_max=10.0)
    ch = AcousticChannel(cfg, [1, 2], seed=5)
    pos = {1: (0.0, 0.0), 2: (7.8, 10.4)}
    n_out = 0
    for k in range(400):
        t_tx = 10.0 * k
        ch.transmit(t_tx, 1, FRAME, pos)
        (ping,) = ch.poll(ch.next_event_time())
        ch.transmit(ping.t_rx_start + TURNAROUND, 2, FRAME, pos)
        (reply,) = ch.poll(ch.next_event_time())
        err = C * ((reply.t_rx_start - t_tx) - TURNAROUND) / 2.0 - 13.0
        legs = [g for g in ch.outlier_legs if t_tx <= g.t_start < t_tx + 5.0]
        assert sum(g.excess for g in legs) == pytest.approx(err, abs=1e-6)
        for g in legs:
            assert 2.0 <= g.excess <= 10.0
            rx = ping if g.src == 1 else reply
            assert (g.dst, g.t_rx_start) == (rx.dst, rx.t_rx_start)
        n_out += bool(legs)
    assert n_out == pytest.approx(0.3 * 400, abs=4 * math.sqrt(0.3 * 0.7 * 400))


# ---------------------------------------------------------------- losses


def _loss_pattern(cfg: ChannelConfig, n: int, seed: int = 3) -> list[bool]:
    """True where frame k from node 1 was lost at node 2 (frames spaced, no collisions)."""
    ch = AcousticChannel(cfg, [1, 2], seed=seed)
    pos = {1: (0.0, 0.0), 2: (13.0, 0.0)}
    got = set()
    for k in range(n):
        ch.transmit(float(k), 1, bytes([k & 0xFF]) + FRAME, pos)
        got.update(round(d.t_rx_start) for d in ch.poll(k + 0.9))
    return [k not in got for k in range(n)]


def _p_loss_after_loss(lost: list[bool]) -> float:
    pairs = [b for a, b in zip(lost, lost[1:], strict=False) if a]
    return sum(pairs) / len(pairs)


def test_independent_loss_rate() -> None:
    n = 10000
    lost = _loss_pattern(ChannelConfig(loss_prob=0.25), n)
    assert sum(lost) / n == pytest.approx(0.25, abs=4 * math.sqrt(0.25 * 0.75 / n))
    assert _p_loss_after_loss(lost) == pytest.approx(0.25, abs=0.04)


def test_bursts_make_consecutive_losses_likelier_at_the_same_mean_loss() -> None:
    n = 20000
    burst = ChannelConfig(burst_prob=0.1, burst_mean_frames=3.0)
    # Gilbert-Elliott stationary loss: p L / (1 + p L) = 0.3 / 1.3
    assert burst.mean_loss == pytest.approx(0.3 / 1.3)
    indep = ChannelConfig(loss_prob=burst.mean_loss)
    assert indep.mean_loss == pytest.approx(burst.mean_loss)

    lost_b = _loss_pattern(burst, n)
    lost_i = _loss_pattern(indep, n)
    for lost in (lost_b, lost_i):
        assert sum(lost) / n == pytest.approx(burst.mean_loss, abs=0.02)
    # in a burst the next frame is lost with 1 - 1/L; independently with the mean loss
    assert _p_loss_after_loss(lost_b) == pytest.approx(1 - 1 / 3.0, abs=0.03)
    assert _p_loss_after_loss(lost_i) == pytest.approx(burst.mean_loss, abs=0.03)
    runs, run = [], 0
    for x in lost_b + [False]:
        if x:
            run += 1
        elif run:
            runs.append(run)
            run = 0
    assert statistics.fmean(runs) == pytest.approx(3.0, rel=0.1)


def test_mean_loss_combines_bursts_and_independent_losses() -> None:
    cfg = ChannelConfig(loss_prob=0.1, burst_prob=0.05, burst_mean_frames=4.0)
    pi_b = 0.2 / 1.2
    assert cfg.burst_loss == pytest.approx(pi_b)
    assert cfg.mean_loss == pytest.approx(1 - 0.9 * (1 - pi_b))
    lost = _loss_pattern(cfg, 20000)
    assert sum(lost) / len(lost) == pytest.approx(cfg.mean_loss, abs=0.02)


def _exchanges_lost(cfg: ChannelConfig, n: int, seed: int = 5) -> int:
    """How many of ``n`` ping/reply exchanges between two static nodes were lost (the ping
    or the reply; a reply is sent only to a ping that arrived, as a leader does)."""
    ch = AcousticChannel(cfg, [1, 2], seed=seed)
    pos = {1: (0.0, 0.0), 2: (60.0, 80.0)}
    lost = 0
    for k in range(n):
        ch.transmit(10.0 * k, 1, FRAME, pos)
        ping = ch.poll(ch.next_event_time())  # delivered, or final and lost
        if ping:
            ch.transmit(ping[0].t_rx_start + TURNAROUND, 2, FRAME, pos)
        lost += not (ping and ch.poll(ch.next_event_time()))
    return lost


def test_exchange_loss_sets_the_frame_loss_that_loses_that_share_of_exchanges() -> None:
    cfg = ChannelConfig(exchange_loss=0.4)
    assert cfg.loss_prob == 1.0 - math.sqrt(0.6)
    assert (1.0 - cfg.loss_prob) ** 2 == pytest.approx(0.6, abs=1e-12)
    n = 5000
    lost = _exchanges_lost(cfg, n)
    assert lost / n == pytest.approx(0.4, abs=4 * math.sqrt(0.4 * 0.6 / n))
    assert ChannelConfig(exchange_loss=0.0).loss_prob == 0.0


def test_exchange_loss_replaces_the_loss_prob_of_the_file_and_is_optional() -> None:
    assert ChannelConfig().exchange_loss is None and ChannelConfig().loss_prob == 0.0
    assert ChannelConfig(loss_prob=0.3).loss_prob == 0.3  # without it nothing changes
    assert ChannelConfig(loss_prob=0.3, exchange_loss=0.19).loss_prob == pytest.approx(0.1)
    harsh = load_mission(HARSH)
    assert harsh.mission.channel.loss_prob == 0.2254  # from the file, per frame
    lm = load_mission(HARSH, overrides={"channel": {"exchange_loss": 0.1}})
    assert lm.mission.channel.loss_prob == 1.0 - math.sqrt(0.9)
    # the run folder's mission.toml holds both keys and loads back to the same channel
    back = mission_from_tables(tomllib.loads(lm.resolved_toml()), lm.file)
    assert back.data == lm.data and back.mission.channel == lm.mission.channel
    for bad in (1.0, -0.1, math.nan):
        with pytest.raises(ValidationError, match="exchange_loss"):
            ChannelConfig(exchange_loss=bad)


def test_out_of_range_is_not_heard_and_does_not_interfere() -> None:
    ch = AcousticChannel(ChannelConfig(max_range=500.0), [1, 2, 3], seed=0)
    pos = {1: (0.0, 0.0), 2: (600.0, 0.0), 3: (0.0, 10.0)}
    ch.transmit(0.0, 2, FRAME, pos)  # 600 m from 1, 600.1 m from 3: nobody hears it
    ch.transmit(0.0, 1, b"x" * 15, {1: (0.0, 0.0), 2: (600.0, 0.0), 3: (0.0, 10.0)})
    ds = ch.poll(5.0)
    assert [(d.src, d.dst) for d in ds] == [(1, 3)]
    assert ch.stats.out_of_range == 3
    assert ch.stats.delivered == 1


# ---------------------------------------------------------------- half duplex and collisions


def test_overlapping_frames_collide_at_the_receiver() -> None:
    ch = AcousticChannel(ChannelConfig(), [1, 2, 3], seed=0)
    pos = {1: (0.0, 0.0), 2: (13.0, 0.0), 3: (0.0, 13.0)}
    ch.transmit(0.0, 2, FRAME, pos)
    ch.transmit(AIRTIME - 0.01, 3, FRAME, pos)  # overlaps the tail of 2's frame at 1
    ds = ch.poll(10.0)
    # at 1 both collide; 3 misses 2's frame (it starts talking before the frame is over),
    # but 3's frame reaches 2 (18.4 m away) after 2 has stopped talking
    assert [(d.src, d.dst) for d in ds] == [(3, 2)]
    assert ch.stats.collisions == 2
    assert ch.stats.half_duplex == 1


def test_back_to_back_frames_do_not_collide() -> None:
    ch = AcousticChannel(ChannelConfig(), [1, 2, 3], seed=0)
    pos = {1: (0.0, 0.0), 2: (13.0, 0.0), 3: (13.0, 0.0)}  # same distance to 1
    ch.transmit(0.0, 2, FRAME, pos)
    ch.transmit(AIRTIME, 3, FRAME, pos)
    assert sorted((d.src, d.dst) for d in ch.poll(10.0)) == [(2, 1), (2, 3), (3, 1), (3, 2)]
    assert ch.stats.collisions == 0


def test_later_transmission_still_collides_with_a_frame_being_received() -> None:
    ch = AcousticChannel(ChannelConfig(), [1, 2, 3], seed=0)
    pos = {1: (0.0, 0.0), 2: (13.0, 0.0), 3: (0.0, 13.0)}
    ch.transmit(0.0, 2, FRAME, pos)
    assert ch.poll(0.2) == []  # reception at 1 still under way: nothing final yet
    ch.transmit(0.2, 3, FRAME, pos)
    assert [d for d in ch.poll(10.0) if d.dst == 1] == []
    assert ch.stats.collisions == 2


def test_a_transmitting_node_cannot_receive() -> None:
    ch = AcousticChannel(ChannelConfig(), [1, 2], seed=0)
    pos = {1: (0.0, 0.0), 2: (13.0, 0.0)}
    ch.transmit(0.0, 2, FRAME, pos)
    ch.transmit(0.1, 1, FRAME, pos)  # 1 starts talking while 2's frame arrives
    assert ch.poll(10.0) == []
    assert ch.stats.half_duplex == 2  # and 2 is still talking when 1's frame reaches it
    ch.transmit(20.0, 2, FRAME, pos)
    assert len(ch.poll(30.0)) == 1


def test_stats_account_for_every_frame_and_receiver() -> None:
    cfg = ChannelConfig(loss_prob=0.2, burst_prob=0.05, corrupt_prob=0.1, max_range=20.0)
    burst = Faults([Fault(kind="loss_burst", start=100.0, end=110.0)])
    ch = AcousticChannel(cfg, [1, 2, 3], seed=5, faults=burst)
    for k in range(300):
        pos = {1: (0.0, 0.0), 2: (13.0, 0.0), 3: (0.0, 10.0 + (k % 20))}
        ch.poll(1.0 * k)
        ch.transmit(1.0 * k, 1 + k % 3, FRAME, pos)
        if k % 5 == 0:  # a second talker 0.1 s later: half duplex and collisions
            ch.transmit(1.0 * k + 0.1, 1 + (k + 1) % 3, FRAME, pos)
    ch.poll(1000.0)
    s = ch.stats.as_dict()
    assert sum(v for k, v in s.items() if k != "sent") == 2 * s["sent"]
    assert all(s[k] > 0 for k in s)
    assert ch.pending == 0


# ---------------------------------------------------------------- corruption


def test_corrupted_frames_are_delivered_and_rejected_by_the_crc() -> None:
    ch = AcousticChannel(ChannelConfig(corrupt_prob=1.0), [1, 2], seed=11)
    sender, receiver = AcousticCodec(2, [1]), AcousticCodec(1, [2])
    pos = {1: (0.0, 0.0), 2: (13.0, 0.0)}
    frames = []
    for k in range(500):
        f = sender.encode(RangeReply(2, 1, k % 256, 0.01 * k))
        frames.append(f)
        ch.transmit(float(k), 2, f, pos)
    ds = ch.poll(1000.0)
    assert len(ds) == 500 and ch.stats.corrupted == 500
    for f, d in zip(frames, ds, strict=True):
        n_bits = sum(bin(a ^ b).count("1") for a, b in zip(f, d.frame, strict=True))
        assert 1 <= n_bits <= 3
        assert receiver.decode(d.frame) == []
    assert receiver.stats.frames_ok == 0


# ---------------------------------------------------------------- determinism and config


def _scripted_run(seed: int, dt: float) -> list[Delivery]:
    """200 frames, some overlapping, driven like a fixed-step simulator: at each step poll,
    then send the frames whose (off-grid) start time has come, up to dt late."""
    cfg = ChannelConfig(
        range_sigma=0.3, outlier_prob=0.1, loss_prob=0.1, burst_prob=0.05, corrupt_prob=0.05
    )
    ch = AcousticChannel(cfg, [1, 2, 3], seed=seed)
    schedule = sorted((0.7 * k + 0.0037 * (k % 7) - 0.5 * (k % 5 == 1), k) for k in range(200))
    out: list[Delivery] = []
    step = 0
    while schedule:
        t = step * dt
        out += ch.poll(t)
        while schedule and schedule[0][0] <= t:
            t_tx, k = schedule.pop(0)
            pos = {1: (0.0, 0.0), 2: (13.0, 0.1 * k), 3: (-5.0, 12.0)}
            ch.transmit(t_tx, 1 + k % 3, bytes([k & 0xFF]) * 15, pos)
        step += 1
    out += ch.poll(1e6)
    return out


def test_same_seed_gives_identical_deliveries_whatever_the_poll_cadence() -> None:
    a = _scripted_run(seed=42, dt=0.01)
    b = _scripted_run(seed=42, dt=0.049)
    assert a == b and len(a) > 100
    assert _scripted_run(seed=43, dt=0.01) != a


def test_transmit_may_be_reported_late_by_up_to_the_processing_latency() -> None:
    ch = AcousticChannel(ChannelConfig(processing_latency=0.05), [1, 2, 3], seed=0)
    pos = {1: (0.0, 0.0), 2: (13.0, 0.0), 3: (0.0, 13.0)}
    ch.transmit(5.0, 2, FRAME, pos)
    assert ch.poll(5.1) == []
    ch.transmit(5.06, 3, FRAME, pos)  # started 0.04 s before the latest poll: accepted
    assert [d for d in ch.poll(10.0) if d.dst == 1] == []  # and still collides at 1
    assert ch.stats.collisions == 2
    with pytest.raises(ValueError):
        ch.transmit(9.94, 1, FRAME, pos)  # 0.06 s late: a reception might be final already
    ch.transmit(9.95, 1, FRAME, pos)


def test_transmit_rejects_unknown_node_empty_frame_and_missing_position() -> None:
    ch = AcousticChannel(ChannelConfig(), [1, 2], seed=0)
    pos = {1: (0.0, 0.0), 2: (13.0, 0.0)}
    with pytest.raises(ValueError):
        ch.transmit(6.0, 9, FRAME, pos)
    with pytest.raises(ValueError):
        ch.transmit(6.0, 1, b"", pos)
    with pytest.raises(ValueError):
        ch.transmit(6.0, 1, FRAME, {1: (0.0, 0.0)})
    assert ch.stats.sent == 0


def test_config_validation() -> None:
    with pytest.raises(ValidationError):
        ChannelConfig(outlier_min=5.0, outlier_max=2.0)
    with pytest.raises(ValidationError):
        ChannelConfig(loss_prob=1.5)
    with pytest.raises(ValidationError):
        ChannelConfig(bit_rate=0.0)
    with pytest.raises(ValidationError):
        ChannelConfig(sound_sped=1500.0)  # typo: unknown keys are rejected
