"""Ranging schemes for K followers: tdma, broadcast, owtt (schedules, ranges, periods)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from medusa_onboard.acoustics.messages import SLOT_WRAP, RangeReply
from medusa_onboard.acoustics.owtt_schedule import (
    OwttConfig,
    OwttFollower,
    owtt_period,
    two_way_period,
)
from medusa_onboard.acoustics.ranging import RangingConfig, RangingMaster
from medusa_onboard.acoustics.schemes import (
    BroadcastConfig,
    BroadcastScheme,
    LeaderFrame,
    ReplyTiming,
    TdmaScheme,
    broadcast_period,
    tdma_period,
)

C = 1500.0


def _pings(scheme, t_end: float, dt: float = 0.1):
    out, t = [], 0.0
    while t < t_end:
        p = scheme.poll(round(t, 6))
        if p is not None:
            out.append(p)
        t += dt
    return out


def test_tdma_with_one_follower_is_todays_master():
    cfg = RangingConfig()
    scheme, master = TdmaScheme(cfg, (1,), 1), RangingMaster(cfg, 1)
    for i in range(200):
        t = i * 0.1
        a, b = scheme.poll(t), master.poll(t)
        assert (a is None) == (b is None)
        if a is not None:
            assert (a.src, a.targets, a.seq) == (b.src, (b.target,), b.seq)
            assert a.t_slot == pytest.approx(round(t / 2.0) * 2.0)
            scheme.on_transmitted(a.seq, t)
            master.on_transmitted(b.seq, t)
            reply = RangeReply(src=b.target, target=1, seq=b.seq, heading=0.0)
            t_rx = t + 0.4 + 2 * 13.0 / C
            ra, rb = scheme.on_reply(t_rx, reply), master.on_reply(t_rx, reply)
            assert ra == rb and ra.range == pytest.approx(13.0)


def test_tdma_shares_one_schedule_between_followers():
    cfg = RangingConfig()
    followers = (11, 12, 13)
    per = {f: _pings(TdmaScheme(cfg, followers, f), 60.0) for f in followers}
    times = sorted(p.t_slot for ps in per.values() for p in ps)
    assert times == pytest.approx([2.0 * j for j in range(len(times))])  # one per slot
    for k, f in enumerate(followers):
        ps = per[f]
        assert [p.t_slot for p in ps] == pytest.approx([2.0 * (k + 3 * m)
                                                         for m in range(len(ps))])
        assert [p.targets[0] for p in ps[:4]] == [2, 3, 2, 3]
    assert tdma_period(cfg, 3) == 12.0 and tdma_period(cfg, 1) == 4.0


def test_tdma_refuses_a_follower_not_in_the_fleet():
    with pytest.raises(ValueError, match="follower 9 is not in"):
        TdmaScheme(RangingConfig(), (1, 4), 9)


def test_reply_delays_that_could_overlap_are_refused():
    with pytest.raises(ValueError, match="leaders 2 and 3.*overlap.*0.323 s"):
        ReplyTiming(delays=(0.4, 0.6))
    with pytest.raises(ValueError, match="leader 2 = 0.2 s.*ping_airtime"):
        ReplyTiming(delays=(0.2, 0.75))
    with pytest.raises(ValueError, match="one per leader"):
        ReplyTiming(delays=(0.4,))
    with pytest.raises(ValueError, match="slot = 1.4 s is shorter.*1.456 s.*next follower"):
        BroadcastConfig(slot=1.4)
    BroadcastConfig(slot=1.456)


@given(st.floats(-40, -2), st.floats(-30, 30), st.floats(0, 0.2))
def test_default_reply_delays_never_overlap_at_a_follower(x, y, late_start):
    tm = ReplyTiming()
    d = tm.baseline
    r2, r3 = math.hypot(x, y + d / 2), math.hypot(x, y - d / 2)
    a2 = late_start + tm.delay_of(2) + 2 * r2 / C
    a3 = late_start + tm.delay_of(3) + 2 * r3 / C
    assert a3 - a2 >= tm.reply_airtime + tm.guard - 1e-12


def test_broadcast_ping_gets_both_ranges_with_the_leaders_own_delays():
    cfg = BroadcastConfig()
    s = BroadcastScheme(cfg, (1, 4), 4)
    assert s.poll(1.9) is None
    p = s.poll(2.05)
    assert p.targets == (2, 3) and p.t_slot == 2.0 and p.src == 4
    s.on_transmitted(p.seq, 2.06, t_tx_modem=100.0)
    r2, r3 = 12.0, 14.5
    rep2 = RangeReply(src=2, target=4, seq=p.seq, heading=0.1)
    rep3 = RangeReply(src=3, target=4, seq=p.seq, heading=0.2, late=0.001)
    # the modem's clock times the exchange: the vehicle instants (3.0) do not enter it
    m3 = s.on_reply(3.0, rep3, t_rx_modem=100.0 + 0.75 + 0.001 + 2 * r3 / C)
    m2 = s.on_reply(3.0, rep2, t_rx_modem=100.0 + 0.4 + 2 * r2 / C)
    assert m2.range == pytest.approx(r2) and m3.range == pytest.approx(r3)
    assert s.on_reply(3.1, rep2) is None  # already answered
    assert s.stats.ok == 2 and s.stats.stale == 1
    assert broadcast_period(cfg, 2) == 4.0


def test_broadcast_counts_the_unanswered_and_rejects_strangers():
    s = BroadcastScheme(BroadcastConfig(), (1,), 1)
    p = s.poll(0.0)
    s.on_transmitted(p.seq, 0.0)
    assert s.on_reply(0.5, RangeReply(src=2, target=1, seq=(p.seq + 1) % 256,
                                      heading=0.0)) is None
    assert s.on_reply(0.5, RangeReply(src=7, target=1, seq=p.seq, heading=0.0)) is None
    assert s.on_reply(0.5, RangeReply(src=2, target=5, seq=p.seq, heading=0.0)) is None
    ok = s.on_reply(0.4 + 2 * 13 / C, RangeReply(src=2, target=1, seq=p.seq, heading=0.0))
    assert ok.range == pytest.approx(13.0)
    s.poll(1.95)  # leader 3 never answered: one timeout
    assert s.stats.timeouts == 1 and s.stats.stale == 3


def test_broadcast_skips_missed_slots():
    s = BroadcastScheme(BroadcastConfig(), (1, 2, 3), 2)  # slots at 2, 8, 14, ...
    assert s.poll(1.0) is None
    assert s.poll(15.0).t_slot == 14.0  # 2 and 8 missed: not sent in a burst
    assert s.poll(19.9) is None and s.poll(20.0).t_slot == 20.0


def test_owtt_schedule_alternates_leaders_and_round_robins_status():
    cfg = OwttConfig(followers=(1, 4, 5), status_every=4, status_slot=1.5)
    assert cfg.superframe == 5.5
    assert [cfg.leader_of(n) for n in range(6)] == [2, 3, 2, 3, 2, 3]
    assert [cfg.leader_slot_time(n) for n in range(6)] == [0, 1, 2, 3, 5.5, 6.5]
    assert cfg.next_status_slot(0.0, 1) == (0, 4.0)
    assert cfg.next_status_slot(0.0, 4) == (1, 9.5)
    assert cfg.next_status_slot(4.0, 5) == (2, 15.0)
    assert cfg.next_status_slot(4.01, 1) == (3, 20.5)


@given(st.floats(-20.0, 200.0), st.sampled_from([2, 3]), st.integers(1, 12))
def test_next_leader_slot_is_the_first_of_that_leader(t, leader, every):
    cfg = OwttConfig(status_every=every)
    n, tn = cfg.next_leader_slot(t, leader)
    assert tn >= t - 1e-9 and cfg.leader_of(n) == leader
    assert tn == cfg.leader_slot_time(n)
    earlier = [m for m in range(n - 30, n) if cfg.leader_of(m) == leader]
    assert all(cfg.leader_slot_time(m) < t - 1e-9 for m in earlier)


def test_owtt_pseudo_range_is_range_plus_the_clock_offset():
    cfg = OwttConfig()
    f = OwttFollower(cfg, 1)
    offset, r = 0.004, 12.0  # follower clock 4 ms ahead of GNSS
    n, tn = cfg.next_leader_slot(30.0, 3)
    pr = f.on_frame(tn + r / C + offset, LeaderFrame(src=3, slot=n))
    assert pr.leader == 3 and pr.t_slot == tn
    assert pr.rho == pytest.approx(r + C * offset)
    assert f.on_frame(tn + r / C, LeaderFrame(src=2, slot=n)) is None  # not 2's slot
    assert f.on_frame(tn + 1.0, LeaderFrame(src=3, slot=n)) is None  # 1500 m: impossible
    assert (f.stats.frames, f.stats.frames_invalid) == (1, 2)


def test_owtt_two_way_in_the_status_slot_is_clock_free():
    cfg = OwttConfig(followers=(1, 4), two_way_every=2)
    f = OwttFollower(cfg, 4)
    offset = 0.05  # 75 m of pseudo-range, none of two-way range
    pings = _pings(f, 80.0)
    assert [p.t_slot for p in pings] == [21.5, 44.5, 67.5]
    assert [p.targets for p in pings] == [(2, 3), (), (2, 3)]
    f = OwttFollower(cfg, 4)
    assert f.poll(21.4) is None
    p = f.poll(21.5)
    t_tx = p.t_slot + offset
    f.on_transmitted(p.seq, t_tx)
    m = f.on_reply(t_tx + 0.75 + 2 * 16.0 / C, RangeReply(src=3, target=4, seq=p.seq,
                                                         heading=0.0))
    assert m.range == pytest.approx(16.0)
    assert two_way_period(cfg, 2) == 2 * 11.5 * 2
    assert two_way_period(OwttConfig(), 1) == math.inf


def test_owtt_on_a_vehicle_clock_dates_frames_on_the_gnss_time_set_at_the_surface():
    """On hardware the vehicle clock is the daemon's monotonic clock since its start; the
    vehicle link's GNSS time (``common_offset``) sets the follower's clock at the surface
    and is held after the dive: frames are dated on it, status slots found on it."""
    cfg = OwttConfig()
    f = OwttFollower(cfg, 1)
    f.common_offset = None  # no GNSS time yet: nothing can be dated, no slot is ours
    assert all(f.poll(t) is None for t in (0.0, 50.0, 100.0))
    n, tn = cfg.next_leader_slot(1.766e9, 3)  # 2025-12 in Unix seconds
    off = tn - 100.2345678  # the frame left 100.23 s after the daemon started
    r = 37.0
    t_rx = tn - off + r / C  # its reception on the vehicle clock
    assert f.on_frame(t_rx, LeaderFrame(3, n % SLOT_WRAP)) is None
    assert (f.stats.frames_no_clock, f.stats.frames) == (1, 0)
    f.common_offset = off  # the first GNSS time, at the surface
    pr = f.on_frame(t_rx, LeaderFrame(3, n % SLOT_WRAP))
    assert pr.t_slot == tn and pr.t_rx == t_rx  # GNSS time; vehicle clock
    assert pr.rho == pytest.approx(r, abs=2e-3)  # 1e9 s in a double: 0.24 us steps
    drifted = f.on_frame(t_rx + 0.002, LeaderFrame(3, n % SLOT_WRAP))  # 2 ms of drift
    assert drifted.rho == pytest.approx(r + C * 0.002, abs=2e-3)  # the estimator's offset
    pings, t = [], 100.0
    while t < 100.0 + 3 * cfg.superframe:
        p = f.poll(t)
        if p is not None:
            pings.append(p)
        t += 0.1
    assert len(pings) >= 2
    for p in pings:  # sent on the vehicle clock, in status slots of GNSS time
        q = (p.t_slot + off - cfg.status_slot_time(0)) / cfg.superframe
        assert q == pytest.approx(round(q), abs=1e-6)
    assert f.stats.statuses == len(pings)


def test_owtt_status_slot_must_hold_a_two_way_exchange():
    with pytest.raises(ValueError, match="status_slot = 1.0 s cannot hold"):
        OwttConfig(two_way_every=1, status_slot=1.0)
    with pytest.raises(ValueError, match="slot = 0.5 s is shorter"):
        OwttConfig(slot=0.5)


def test_update_period_per_follower_against_k():
    tdma, bc, ow = RangingConfig(), BroadcastConfig(), OwttConfig(two_way_every=1)
    assert [tdma_period(tdma, k) for k in (1, 2, 4, 6)] == [4.0, 8.0, 16.0, 24.0]
    assert [broadcast_period(bc, k) for k in (1, 2, 4, 6)] == [2.0, 4.0, 8.0, 12.0]
    p1, p6 = owtt_period(ow, 1), owtt_period(ow, 6)
    assert p1 == pytest.approx(2.3) and abs(p6 - p1) / p1 <= 0.05


def test_owtt_measured_period_matches_the_formula():
    cfg = OwttConfig(followers=tuple(range(10, 16)))
    t, frames = 0.0, []
    while t < 600.0:
        _, t = cfg.next_leader_slot(t + 1e-6, 2)
        frames.append(t)
    gaps = [b - a for a, b in zip(frames, frames[1:], strict=False)]
    assert sum(gaps) / len(gaps) == pytest.approx(owtt_period(cfg, 6), rel=0.01)


def test_leader_reply_for_uses_its_own_delay_in_modem_time():
    tm = ReplyTiming()
    r = tm.reply_for(3, t_rx=10.0, src=1, seq=7, t_rx_modem=55.0)
    assert (r.t_send, r.t_send_modem, r.target, r.seq) == (10.75, 55.75, 1, 7)


def _drive(scheme, t_end: float, r: dict[int, float], leader_frames=None):
    """One follower through the scheme's interface on an ideal channel (no loss; replies
    after each leader's delay): {leader: [range or pseudo-range, ...]}."""
    got: dict[int, list[float]] = {2: [], 3: []}
    delays = {2: 0.4, 3: 0.75}
    due: list[tuple[float, object]] = []
    for i in range(int(t_end * 10)):
        t = i / 10
        for when, what in sorted(due, key=lambda d: d[0]):
            if when <= t:
                due.remove((when, what))
                m = (scheme.on_frame(when, what) if isinstance(what, LeaderFrame)
                     else scheme.on_reply(when, what))
                if m is not None:
                    got[m.leader].append(m.range if hasattr(m, "range") else m.rho)
        p = scheme.poll(t)
        if p is not None:
            scheme.on_transmitted(p.seq, p.t_slot)
            for ld in p.targets:
                dl = 0.4 if isinstance(scheme, TdmaScheme) else delays[ld]
                due.append((p.t_slot + dl + 2 * r[ld] / C,
                            RangeReply(src=ld, target=p.src, seq=p.seq, heading=0.0)))
        for n, tn, ld in leader_frames(t) if leader_frames else ():
            due.append((tn + r[ld] / C, LeaderFrame(src=ld, slot=n)))
    return got


def test_every_scheme_gives_the_ranges_its_period_promises():
    r = {2: 12.0, 3: 14.0}
    fleet = (1, 4, 5, 6)
    tdma, bc, ow = RangingConfig(), BroadcastConfig(), OwttConfig(followers=fleet)

    def frames(t):  # the leaders' side of owtt: every slot starting in [t, t + 0.1)
        out = []
        for ld in (2, 3):
            n, tn = ow.next_leader_slot(t, ld)
            if tn < t + 0.1 - 1e-9:
                out.append((n, tn, ld))
        return out

    t_end = 240.0
    for scheme, period, fr in (
        (TdmaScheme(tdma, fleet, 5), tdma_period(tdma, 4), None),
        (BroadcastScheme(bc, fleet, 5), broadcast_period(bc, 4), None),
        (OwttFollower(ow, 5), owtt_period(ow, 4), frames),
    ):
        got = _drive(scheme, t_end, r, fr)
        for ld in (2, 3):
            assert len(got[ld]) == pytest.approx(t_end / period, abs=1.5), type(scheme)
            assert got[ld] == pytest.approx([r[ld]] * len(got[ld]))
