"""The follower's side of broadcast and owtt (roles/follower_ranging.py) with several
followers: what each sends on the air, and when."""

from __future__ import annotations

import pytest

from medusa_onboard.acoustics.messages import BROADCAST, AcousticCodec, RangeReply
from medusa_onboard.acoustics.owtt_schedule import OwttConfig
from medusa_onboard.acoustics.scheme_config import RangingPlan
from medusa_onboard.acoustics.schemes import ReplyTiming
from medusa_onboard.roles.follower_ranging import SchemeRanging, follower_scheme

FLEET = (1, 4, 5)
C = 1500.0


def _sent(r: SchemeRanging, t_end: float) -> list[tuple[float, int, int]]:
    out, k = [], 0
    while k * 0.1 < t_end:
        t = round(k * 0.1, 6)
        p = r.poll(t)
        if p is not None:
            out.append((t, p.target, p.seq))
            r.on_transmitted(p.seq, t)
        k += 1
    return out


def test_broadcast_followers_ping_every_leader_in_their_own_slots():
    plan = RangingPlan(scheme="broadcast")
    for k, own in enumerate(FLEET):
        sent = _sent(SchemeRanging(plan, FLEET, own), 30.0)
        assert [t for t, _, _ in sent] == pytest.approx([2.0 * (k + 3 * j)
                                                         for j in range(len(sent))])
        assert {target for _, target, _ in sent} == {BROADCAST}


def test_owtt_followers_send_statuses_in_their_slots_and_every_nth_a_two_way_ping():
    plan = RangingPlan(scheme="owtt", owtt=OwttConfig(status_every=6, status_slot=1.5,
                                                      two_way_every=2))
    cfg = plan.with_followers(FLEET).owtt
    for k, own in enumerate(FLEET):
        sent = _sent(SchemeRanging(plan, FLEET, own), 120.0)
        mine = [q for q in range(20) if q % 3 == k and cfg.status_slot_time(q) < 120.0]
        assert len(sent) == len(mine) >= 5  # one status slot in 3 superframes of 7.5 s
        for j, (t, target, _) in enumerate(sent):
            start = cfg.status_slot_time(k + 3 * j)
            assert start <= t <= start + 0.1 + 1e-9
            assert target == (BROADCAST if j % 2 == 0 else own)  # two-way, then status


def test_a_two_way_reply_becomes_a_range_after_the_leaders_own_delay():
    plan = RangingPlan(scheme="broadcast")
    r = SchemeRanging(plan, FLEET, 4)
    (t, _, seq), = _sent(r, 2.5)
    timing: ReplyTiming = plan.broadcast.timing
    rng = 20.0
    got = r.on_reply(t + 2 * rng / C + timing.delay_of(3), RangeReply(3, 4, seq, 0.0))
    assert got is not None and got.leader == 3 and got.range == pytest.approx(rng)
    assert r.stats.ok == 1


def test_tdma_is_not_a_scheme_of_this_module():
    with pytest.raises(ValueError, match="tdma"):
        follower_scheme(RangingPlan(), FLEET, 1)


def test_the_ping_on_the_air_names_every_leader_or_nobody():
    plan = RangingPlan(scheme="owtt", owtt=OwttConfig(two_way_every=2))
    r = SchemeRanging(plan, (1,), 1)
    codec, leader = AcousticCodec(1, (2, 3)), AcousticCodec(2, (1,))
    targets = []
    for t in (10.0, 21.5, 33.0):
        p = r.poll(t)
        assert p is not None
        (msg,) = leader.decode(codec.encode(p))
        targets.append(msg.target)
    assert targets == [BROADCAST, 1, BROADCAST]


def test_an_owtt_follower_takes_its_clock_from_the_vehicle_links_gnss_time():
    """The follower core hands each sample's ``common_offset`` (GNSS time minus the vehicle
    clock, None before the first GNSS time) to the owtt scheme; the stop event counts the
    frames heard before it was set. Two-way schemes need no common clock."""
    from medusa_onboard.acoustics.messages import LeaderFrame
    from medusa_onboard.daemon.role_core import role_report
    from medusa_onboard.roles.core_io import NavSample
    from medusa_onboard.roles.follower import Follower
    from medusa_onboard.roles.follower_config import FollowerConfig

    f = Follower(FollowerConfig(estimator="owtt", ranging={"scheme": "owtt"}, speed_prior=0.5))
    cfg = f.ranging.scheme.cfg
    f.on_sensors(NavSample(t=12.0, heading=0.0, yaw_rate=0.0, surge=0.0, common_offset=None))
    assert f.ranging.poll(cfg.status_slot_time(0) + 0.01) is None  # no slot known yet
    codec = AcousticCodec(3, (1,))
    n, tn = cfg.next_leader_slot(10.0, 3)
    f.on_packet(tn + 0.02, tn + 0.01, codec.encode(LeaderFrame(3, n)))
    assert role_report(f)["owtt"]["frames_no_clock"] == 1
    f.on_sensors(NavSample(t=12.0, heading=0.0, yaw_rate=0.0, surge=0.0, common_offset=0.0))
    f.on_packet(tn + 0.02, tn + 0.01, codec.encode(LeaderFrame(3, n)))
    report = role_report(f)["owtt"]
    assert (report["frames"], report["frames_no_clock"], report["common_offset"]) == (1, 1, 0.0)
    two_way = SchemeRanging(RangingPlan(scheme="broadcast"), (1,), 1)
    two_way.set_clock(None)  # nothing to date: its pings go as before
    assert two_way.poll(0.0) is not None


@pytest.mark.parametrize("scheme", ["broadcast", "owtt"])
def test_a_ping_lead_asks_for_each_ping_ahead_and_sends_it_at_its_slots_start(scheme):
    """A modem that needs its transmission ahead (an EvoLogics on its own clock:
    ``ping_lead``) gets each ping ``lead`` before its slot, timed for the slot's start, as
    tdma's RangingMaster does; without a lead the ping goes at the first poll in its slot."""
    plan = RangingPlan(scheme=scheme)

    def asked(r: SchemeRanging) -> list[tuple[float, float]]:
        out = []
        for k in range(600):
            t = round(k * 0.1, 6)
            if r.poll(t) is not None:
                out.append((t, r.send_time(t)))
        return out

    plain = asked(SchemeRanging(plan, FLEET, 4))
    ahead = asked(SchemeRanging(plan, FLEET, 4, lead=0.25))
    assert len(plain) >= 2 and len(ahead) == len(plain)
    assert all(t == sent for t, sent in plain)  # polled on the slot: sent at once
    assert [sent for _, sent in ahead] == pytest.approx([t for t, _ in plain])
    assert all(sent - t == pytest.approx(0.2) for t, sent in ahead)  # asked 0.2 s ahead
    with pytest.raises(ValueError, match="lead must be >= 0 s"):
        SchemeRanging(plan, FLEET, 4, lead=-0.1)
