import pytest

from medusa_onboard.acoustics.messages import RangePing, RangeReply
from medusa_onboard.acoustics.ranging import (
    RangingConfig,
    RangingMaster,
    RangingResponder,
    two_way_range,
)

CFG = RangingConfig(leaders=(2, 3), slot=2.0, turnaround=0.4, reply_timeout=1.9)
C = CFG.sound_speed


def exchange(master, responder, t, dist, heading=0.5):
    ping = master.poll(t)
    assert ping is not None
    master.on_transmitted(ping.seq, t)
    t_ping_rx = t + dist / C
    sched = responder.on_ping(t_ping_rx, ping)
    t_reply_rx = sched.t_send + dist / C
    reply = RangeReply(src=responder.own_id, target=1, seq=sched.seq, heading=heading)
    return master.on_reply(t_reply_rx, reply)


def test_range_from_timestamps():
    assert two_way_range(10.0, 10.4 + 2 * 13.0 / C, 0.4, C) == pytest.approx(13.0)


def test_pings_alternate_leaders_in_slots_and_ranges_are_exact():
    m = RangingMaster(CFG, 1)
    r2, r3 = RangingResponder(CFG, 2), RangingResponder(CFG, 3)
    m2 = exchange(m, r2, 0.0, 13.0)
    assert m.poll(1.0) is None  # inside the slot
    m3 = exchange(m, r3, 2.0, 20.0)
    assert (m2.leader, m3.leader) == (2, 3)
    assert m2.range == pytest.approx(13.0) and m3.range == pytest.approx(20.0)
    assert m3.t_mid == pytest.approx(2.0 + (0.4 + 40.0 / C) / 2)
    assert m.stats.ok == 2 and m.stats.requested == 2


def test_timeout_is_a_loss_and_late_reply_is_stale():
    m = RangingMaster(CFG, 1)
    ping = m.poll(0.0)
    m.on_transmitted(ping.seq, 0.0)
    late = RangeReply(src=2, target=1, seq=ping.seq, heading=0.0)
    assert m.on_reply(1.95, late) is None
    assert m.stats.stale == 1
    m.poll(2.0)
    assert m.stats.timeouts == 1


@pytest.mark.parametrize(
    "reply",
    [
        RangeReply(src=3, target=1, seq=1, heading=0.0),  # wrong leader
        RangeReply(src=2, target=4, seq=1, heading=0.0),  # not for us
        RangeReply(src=2, target=1, seq=9, heading=0.0),  # wrong sequence
    ],
)
def test_mismatched_replies_never_become_ranges(reply):
    m = RangingMaster(CFG, 1)
    ping = m.poll(0.0)
    m.on_transmitted(ping.seq, 0.0)
    assert ping.seq == 1
    assert m.on_reply(0.5, reply) is None
    assert m.stats.stale == 1 and m.stats.ok == 0


def test_responder_answers_only_its_own_pings():
    r = RangingResponder(CFG, 2)
    assert r.on_ping(1.0, RangePing(src=1, target=3, seq=1)) is None
    assert r.on_ping(1.0, RangePing(src=7, target=2, seq=1)) is None
    s = r.on_ping(1.0, RangePing(src=1, target=2, seq=5))
    assert s.t_send == pytest.approx(1.4) and s.seq == 5 and s.target == 1


def test_missed_slots_are_skipped_not_burst():
    m = RangingMaster(CFG, 1)
    m.poll(0.0)
    ping = m.poll(9.0)  # caller stalled for 9 s
    assert ping is not None and m.poll(9.5) is None
    assert m.next_ping_time() == pytest.approx(10.0)


def test_bad_ranging_config_is_refused():
    with pytest.raises(ValueError):
        RangingConfig(slot=2.0, reply_timeout=2.5)
    with pytest.raises(ValueError):
        RangingConfig(turnaround=2.0, reply_timeout=1.9)
