"""The ranging schemes end to end in `medusa-sitl simulate` (one follower): owtt converges
with a drifting clock, its follower transmits only in its status slots and its leaders on
theirs, broadcast gets both leaders' ranges from each ping, the mission refuses a frame
that does not fit, and the world's clock drift."""

from __future__ import annotations

import math

import pytest
from conftest import MISSIONS

from medusa_onboard.acoustics.messages import LEADER_FRAME_BYTES, AcousticCodec, LeaderFrame
from medusa_onboard.common.config import ConfigError
from sitl.mission import load_mission
from sitl.simulate import Simulation, simulate_mission
from sitl.world import World, start_poses

OWTT = MISSIONS / "paper_lawnmower_owtt.toml"
BROADCAST = MISSIONS / "paper_lawnmower_broadcast.toml"


def _recorded(path, duration: float, **kw):
    """A Simulation of ``path`` cut to ``duration`` that records every transmission (world
    time of its start, source, frame) as it goes on the channel."""
    lm = load_mission(path, overrides={"duration": duration, "settle_time": 10.0, **kw})
    sim = Simulation(lm)
    sent = []
    real = sim.world.transmit_acoustic

    def transmit(t_start, src, frame, header=0):
        sent.append((t_start, src, frame))
        real(t_start, src, frame, header)

    sim.world.transmit_acoustic = transmit
    return sim, lm, sent


def test_owtt_follower_converges_on_the_paper_mission_at_1_ppm():
    res = simulate_mission(str(OWTT), seed=1)
    m = res.metrics
    assert m["eps_rms"] <= 0.2 and m["delta_p95"] <= 0.6
    assert m["following_fraction"] >= 0.95
    assert m["ranges_requested"] >= 30 and m["ranges_timeout"] <= 2  # the two-way ones


def test_owtt_estimates_the_drifting_clock():
    lm = load_mission(OWTT, overrides={"duration": 400.0, "settle_time": 10.0})
    sim = Simulation(lm)
    sim.run()
    f = sim.follower.estimate.filter
    drift = lm.mission.fleet.followers[0].clock_drift_ppm * 1e-6
    assert f.offset == pytest.approx(drift * f.t, abs=2e-4)  # 0.3 m of pseudo-range
    assert sim.follower.estimate.two_way_fused >= 8


def test_under_owtt_the_follower_sends_only_in_its_status_slots_and_leaders_on_theirs():
    sim, lm, sent = _recorded(OWTT, 200.0)
    sim.run()
    cfg = lm.plan.ranging.owtt
    air = lm.mission.airtime
    rx = AcousticCodec(9, (1, 2, 3))
    follower = [(t, f) for t, src, f in sent if src == 1]
    assert len(follower) >= 25  # a status every 7.5 s
    for t, frame in follower:
        q = math.floor((t - cfg.status_slot_time(0)) / cfg.superframe + 1e-9)
        start = cfg.status_slot_time(q)
        assert start - 1e-3 <= t and t + air(len(frame)) <= start + cfg.status_slot
    frames = 0
    for t, src, frame in sent:
        if src == 1:
            continue
        for msg in rx.decode(frame):
            if isinstance(msg, LeaderFrame):
                frames += 1
                n = cfg.unwrap(msg.slot, t)
                assert cfg.leader_of(n) == src and t == pytest.approx(cfg.leader_slot_time(n))
                assert t + air(len(frame)) <= cfg.leader_slot_time(n) + cfg.slot
            else:  # a reply to a two-way ping: inside the status slot
                q = math.floor((t - cfg.status_slot_time(0)) / cfg.superframe + 1e-9)
                start = cfg.status_slot_time(q)
                assert start <= t and t + air(len(frame)) <= start + cfg.status_slot
    assert frames >= 150  # 2 frames per 2.5 s


def test_broadcast_gets_both_leaders_ranges_from_every_ping():
    sim, lm, sent = _recorded(BROADCAST, 200.0)
    res = sim.run()
    pings = [t for t, src, _ in sent if src == 1]
    assert len(pings) >= 95  # one per 2 s slot
    st = sim.follower.ranging.stats
    assert st.requested == 2 * len(pings) and st.ok >= st.requested - 2
    for leader in (2, 3):
        t = res.ranges["t"][res.ranges["leader"] == leader]
        assert float((t[1:] - t[:-1]).mean()) == pytest.approx(2.0, abs=0.05)


@pytest.mark.parametrize(("override", "key"), [
    ({"ranging": {"owtt": {"frame_airtime": 0.25}}}, "ranging.owtt.frame_airtime"),
    ({"channel": {"bit_rate": 300.0}, "ranging": {"turnaround": 0.6}},
     "ranging.owtt.timing.ping_airtime"),
    ({"ranging": {"owtt": {"slot": 0.6}}}, "slot = 0.6 s is shorter than frame_airtime"),
])
def test_the_mission_refuses_a_frame_that_does_not_fit(override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_mission(OWTT, overrides=override)


def test_the_leader_frame_at_its_real_airtime_is_accepted():
    lm = load_mission(OWTT, overrides={"ranging": {"owtt": {
        "frame_airtime": 8 * LEADER_FRAME_BYTES / 500.0}}})
    assert lm.plan.ranging.owtt.frame_airtime == pytest.approx(0.288)


def test_a_follower_clock_drifts_from_zero_at_the_start_and_zero_drift_is_exactly_zero():
    lm = load_mission(OWTT)
    w = World(lm.mission, start_poses(lm, sim_centre(lm)), sim_centre(lm))
    assert w.clock_offset(1) == 0.0
    w.step(1000)  # 10 s
    assert w.clock_offset(1) == pytest.approx(1e-6 * 10.0)
    assert w.clock_offset(2) == 0.0 and w.clock_offset(3) == 0.0
    base = load_mission(MISSIONS / "paper_lawnmower_improved.toml")
    w0 = World(base.mission, start_poses(base, sim_centre(base)), sim_centre(base))
    w0.step(1000)
    assert w0.clock_offset(1) == 0.0


def sim_centre(lm):
    from medusa_onboard.guidance.paths import path_from_config
    return path_from_config(lm.mission.path)


@pytest.mark.parametrize(("core", "match"), [
    ({"estimator": "joint"}, "estimator 'joint' with ranging.scheme 'owtt'"),
    ({"owtt": {"sound_speed": 1490.0}}, "owtt.sound_speed is ranging.sound_speed"),
])
def test_owtt_needs_its_estimator_and_one_sound_speed(core, match):
    with pytest.raises(ConfigError, match=match):
        load_mission(OWTT, overrides={"follower": {"core": core}})
