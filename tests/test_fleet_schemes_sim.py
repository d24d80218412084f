"""Broadcast and owtt with K followers in `medusa-sitl simulate` (issue 19): every follower
converges to its own slot, transmits only in its own slots (the leaders' frames in
theirs), no two frames overlap at any receiver, and the mission refuses mode timers that
the scheme's gaps would trip."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from conftest import MISSIONS

from medusa_onboard.acoustics.messages import AcousticCodec, LeaderFrame
from medusa_onboard.common.config import ConfigError
from sitl.mission import load_mission
from sitl.simulate import Simulation

DURATION = 300.0
CASES = [("fleet_k2_broadcast.toml", 2), ("fleet_k4_broadcast.toml", 4),
         ("fleet_k2_owtt.toml", 2), ("fleet_k4_owtt.toml", 4)]


def _run(name: str):
    """``name`` cut to :data:`DURATION`, seed 1, with every transmission recorded (start
    time, source, frame) as it goes on the channel."""
    lm = load_mission(MISSIONS / name, seed=1,
                      overrides={"duration": DURATION, "settle_time": 150.0})
    sim = Simulation(lm)
    sent: list[tuple[float, int, bytes]] = []
    real = sim.world.transmit_acoustic

    def transmit(t_start, src, frame, header=0):
        sent.append((t_start, src, frame))
        real(t_start, src, frame, header)

    sim.world.transmit_acoustic = transmit
    return lm, sim, sim.run(), sent


@pytest.fixture(scope="module", params=CASES, ids=[c[0] for c in CASES])
def case(request):
    name, k = request.param
    return (k, *_run(name))


def test_every_follower_converges_to_its_own_slot_and_none_comes_close(case):
    k, lm, sim, res, _ = case
    m = res.metrics
    assert len(m["followers"]) == k
    for i, fm in m["followers"].items():
        assert fm["eps_max"] < 1.5 and fm["delta_max"] < 1.5, i  # last 150 s, own slot
        assert fm["following_fraction"] == 1.0, i
    assert m["closest_approach_min"] >= lm.mission.fleet.bounds.min_separation


def test_each_follower_ranges_both_leaders_at_the_schemes_period(case):
    k, lm, _, res, _ = case
    plan = lm.plan.ranging
    period = (2 * plan.owtt.superframe / plan.owtt.status_every if plan.scheme == "owtt"
              else plan.broadcast.slot * k)
    for fm in res.metrics["followers"].values():
        assert fm["update_period_worst"] == pytest.approx(period, rel=0.06)


def test_no_two_frames_overlap_at_any_receiver(case):
    _, _, sim, _, sent = case
    st = sim.world.channel.stats
    assert st.sent == len(sent) and st.collisions == 0 and st.half_duplex == 0


def _slot_of(t: float, start: float, length: float) -> tuple[int, float]:
    """The slot number of ``t`` [s] in slots of ``length`` from ``start``, and how far in."""
    n = math.floor((t - start) / length + 1e-9)
    return n, t - start - n * length


def test_each_follower_transmits_only_in_its_own_slots(case):
    k, lm, _, _, sent = case
    plan, air = lm.plan.ranging, lm.mission.airtime
    followers = lm.plan.follower_ids
    for index, i in enumerate(followers):
        mine = [(t, f) for t, src, f in sent if src == i]
        assert len(mine) >= DURATION / (k * 8.0), i
        for t, frame in mine:
            if plan.scheme == "broadcast":
                n, into = _slot_of(t, 0.0, plan.broadcast.slot)
                length = plan.broadcast.slot
            else:
                n, into = _slot_of(t, plan.owtt.status_slot_time(0), plan.owtt.superframe)
                length = plan.owtt.status_slot
            assert n % k == index, (i, t)
            assert into + air(len(frame)) <= length + 1e-6, (i, t)


def test_the_leaders_answer_and_send_frames_only_in_the_slots_they_belong_to(case):
    k, lm, _, _, sent = case
    plan, air = lm.plan.ranging, lm.mission.airtime
    rx = AcousticCodec(99, (*lm.plan.follower_ids, *lm.plan.leader_ids))
    frames = 0
    for t, src, frame in sent:
        if src not in lm.plan.leader_ids:
            continue
        for msg in rx.decode(frame):
            if isinstance(msg, LeaderFrame):
                frames += 1
                n = plan.owtt.unwrap(msg.slot, t)
                assert plan.owtt.leader_of(n) == src
                assert t == pytest.approx(plan.owtt.leader_slot_time(n))
                assert t + air(len(frame)) <= plan.owtt.leader_slot_time(n) + plan.owtt.slot
            elif plan.scheme == "broadcast":  # a reply: inside its follower's slot
                n, into = _slot_of(t, 0.0, plan.broadcast.slot)
                assert lm.plan.follower_ids[n % k] == msg.target
                assert into + air(len(frame)) <= plan.broadcast.slot + 1e-6
            else:  # a two-way reply: inside the status slot
                _, into = _slot_of(t, plan.owtt.status_slot_time(0), plan.owtt.superframe)
                assert into + air(len(frame)) <= plan.owtt.status_slot + 1e-6
    if plan.scheme == "owtt":
        assert frames >= 0.95 * 2 * DURATION / (2 * plan.owtt.superframe / plan.owtt.status_every)


@pytest.mark.parametrize(("name", "override", "key"), [
    ("fleet_k6.toml", {"follower": {"core": {"modes": {"lost_after": 12.0}}}},
     "follower.core.modes.lost_after: 12.0 s (follower 1) is under 1.5 x the 12 s between "
     "two ranges of ranging.scheme = 'broadcast' with 6 follower(s)"),
    ("fleet_k6.toml", {"ranging": {"scheme": "tdma"}},
     "ranging.scheme: ranging.scheme = 'tdma' with 6 follower(s) gives each follower a "
     "range of each leader every 24 s, over the 16 s"),
    ("fleet_k4_owtt.toml", {"leaders": {"core": {"follower_silent_after": 30.0}}},
     "leaders.core.follower_silent_after: 30.0 s is under 1.5 x the 30 s"),
])
def test_mode_timers_the_schemes_gaps_would_trip_are_refused(name, override, key):
    with pytest.raises(ConfigError, match=re.escape(key)):
        load_mission(MISSIONS / name, overrides=override)
    load_mission(MISSIONS / name)  # the shipped timers pass


def test_the_gaps_of_the_three_schemes():
    from medusa_onboard.acoustics.scheme_gaps import leader_period, range_gap, report_gap

    tdma = load_mission(MISSIONS / "fleet_k4.toml").plan.ranging
    owtt = load_mission(MISSIONS / "fleet_k6_owtt.toml").plan.ranging
    bc = load_mission(MISSIONS / "fleet_k6_broadcast.toml").plan.ranging
    assert (range_gap(tdma, 6), report_gap(tdma, 6), leader_period(tdma, 6)) == (12, 12, 24)
    assert (range_gap(tdma, 4), leader_period(tdma, 4)) == (8.0, 16.0)  # the most accepted
    assert (range_gap(bc, 6), report_gap(bc, 6), leader_period(bc, 6)) == (12, 12, 12)
    assert (range_gap(owtt, 6), report_gap(owtt, 6)) == (2.5, 45.0)
    assert leader_period(owtt, 6) == leader_period(owtt, 1) == 2.5  # not K's
    assert np.isclose(range_gap(owtt, 1), range_gap(owtt, 6))
