"""The leaders' crab angle on the range reply and the follower's ``current_feedforward``.

- :mod:`medusa_onboard.estimation.current`: the crab angle and surge that hold a course in a
  current, and the current from GNSS, heading and surge, low-passed in NED;
- a leader on a straight path in a steady cross current (the MEDUSA dynamics of a whole
  short mission): its crab estimate converges to ``-asin(c_perp / u)``, its replies carry
  it, the follower receives it; with ``piggyback = "heading"`` (the paper) it sends 0;
- the follower core with ``current_feedforward = "leaders"``: the mean of the fresh crab
  angles, on the heading reference; the config's choices and what they need.

Angles in rad (NED, clockwise from north), speeds in m/s, times in s.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from conftest import MISSIONS

from medusa_onboard.acoustics.messages import CRAB_STEP, AcousticCodec, RangePing, RangeReply
from medusa_onboard.estimation.current import MAX_DT, CurrentEstimator, crab_angle, surge_for
from medusa_onboard.guidance.paths import Arc, Line, Path
from medusa_onboard.roles.core_io import NavSample
from medusa_onboard.roles.follower import Follower
from medusa_onboard.roles.follower_config import FollowerConfig
from medusa_onboard.roles.leader import Leader, LeaderCoreConfig
from sitl.mission import load_mission
from sitl.simulate import Simulation

DEG = math.pi / 180.0


# --- crab angle and surge in a current ---------------------------------------------------------
@pytest.mark.parametrize(("current", "chi", "expected"), [
    ((0.0, 0.1), 0.0, -math.asin(0.2)),  # heading north, current toward east: crab to port
    ((0.0, -0.1), 0.0, math.asin(0.2)),
    ((0.1, 0.0), 0.5 * math.pi, math.asin(0.2)),  # heading east, current toward north
    ((0.1, 0.0), 0.0, 0.0),  # along the course: no crab
    ((0.0, 0.6), 0.0, -0.5 * math.pi),  # faster across than the vehicle: the limit
])
def test_crab_angle_cancels_the_current_across_the_course(current, chi, expected) -> None:
    assert crab_angle(current, chi, 0.5) == pytest.approx(expected)


def test_surge_for_gives_the_speed_over_ground_along_the_course() -> None:
    c, chi, v = (0.03, 0.08), 0.7, 0.5
    u = surge_for(c, chi, v)
    psi = chi + crab_angle(c, chi, u)
    vn, ve = u * math.cos(psi) + c[0], u * math.sin(psi) + c[1]
    assert math.hypot(vn, ve) == pytest.approx(v)
    assert math.atan2(ve, vn) == pytest.approx(chi)
    assert surge_for((1.0, 0.0), 0.0, 0.5) == 0.0  # a current faster along: not astern


# --- the current estimator ---------------------------------------------------------------------
def drift(est: CurrentEstimator, t_end: float, current: tuple[float, float], heading: float,
          surge: float, gps_sigma: float = 0.0, seed: int = 1, dt: float = 0.1) -> None:
    """Samples every ``dt`` up to ``t_end`` of a vehicle at ``surge`` along ``heading`` in
    ``current``, its GNSS with noise ``gps_sigma`` [m] per axis."""
    rng = random.Random(seed)
    x = y = 0.0
    for k in range(round(t_end / dt) + 1):
        est.update(k * dt, x + rng.gauss(0, gps_sigma), y + rng.gauss(0, gps_sigma),
                   heading, surge)
        x += dt * (surge * math.cos(heading) + current[0])
        y += dt * (surge * math.sin(heading) + current[1])


def test_current_estimator_starts_as_a_running_mean_and_settles_within_noise() -> None:
    """Given out once tau / 2 of samples are in, exact then without noise (no lag from a
    zero start); with the simulator's GNSS noise (0.1 m at 10 Hz) within 0.01 m/s after
    120 s."""
    est = CurrentEstimator(60.0)
    drift(est, 29.9, (0.02, -0.07), 1.0, 0.5)
    assert est.current is None
    drift(est, 30.0, (0.02, -0.07), 1.0, 0.5)
    assert est.current == pytest.approx((0.02, -0.07))
    est = CurrentEstimator(60.0)
    drift(est, 120.0, (0.02, -0.07), 1.0, 0.5, gps_sigma=0.1)
    assert est.current is not None
    assert math.dist(est.current, (0.02, -0.07)) < 0.01


def test_current_estimator_low_passes_in_two_stages_and_skips_gaps_and_holds() -> None:
    """Two first-order stages of tau / 2 = 5 s: once 5 s of samples are in, one sample of
    0.1 m/s north moves the first stage by 0.1 a and the estimate by 0.1 a^2, a = dt / 5 s.
    A gap longer than MAX_DT and a held sample leave the estimate as it was."""
    est = CurrentEstimator(10.0)
    est.update(0.0, 0.0, 0.0, 0.0, 0.0)
    est.update(20.0, 1.0, 0.0, 0.0, 0.0)  # a step longer than MAX_DT: not used
    assert est.current is None
    assert MAX_DT < 20.0
    for k in range(1, 101):  # 10 s at rest: running mean of zeros
        est.update(20.0 + 0.1 * k, 1.0, 0.0, 0.0, 0.0)
        assert (est.current is None) == (k < 50)  # given out from tau / 2 = 5 s
    assert est.current == pytest.approx((0.0, 0.0))
    est.update(30.1, 1.01, 0.0, 0.0, 0.0)  # one sample of 0.1 m/s north
    a = 0.1 / 5.0
    assert est.current == pytest.approx((0.1 * a * a, 0.0))
    held = est.current
    est.update(30.2, 1.5, 0.3, 0.0, 0.0, hold=True)  # 5 m/s for 0.1 s: held, not used
    assert est.current == held
    est.update(30.3, 1.5, 0.3, 0.0, 0.0)  # at rest from the held sample on
    assert est.current is not None and est.current[0] < 0.1 * a * a * 3
    est.reset()
    assert est.current is None


# --- a leader in a steady cross current (whole short mission) ----------------------------------
CROSS = {  # one straight 400 m leg north, a current toward east across it
    "duration": 300.0,
    "path": {"lawnmower": {"start": [0.0, 0.0], "heading_deg": 0.0, "leg_length": 400.0,
                           "legs": 1}},
    "current": {"north": 0.0, "east": 0.1},
}


def run_cross(piggyback: str, speed_over_ground: bool = False) -> tuple[Simulation, np.ndarray]:
    """The improved paper mission on CROSS, run for 300 s (the path's first 150 m): the
    simulation (its cores as they ended) and its truth table."""
    lm = load_mission(MISSIONS / "paper_lawnmower_improved.toml", seed=1, overrides={
        **CROSS, "leaders": {"core": {"piggyback": piggyback,
                                      "speed_over_ground": speed_over_ground}},
        "follower": {"core": {"current_feedforward": "leaders"}}})
    sim = Simulation(lm)
    return sim, sim.run().truth


def last(truth: np.ndarray, column: str, seconds: float = 100.0) -> np.ndarray:
    return truth[column][truth["t"] >= truth["t"][-1] - seconds]


def speed_north(truth: np.ndarray, leader: int, seconds: float = 100.0) -> float:
    """Mean speed over ground along the path (north) of ``leader`` over the last
    ``seconds`` [m/s]."""
    x, t = last(truth, f"x{leader}", seconds), last(truth, "t", seconds)
    return float((x[-1] - x[0]) / (t[-1] - t[0]))


@pytest.fixture(scope="module")
def cross_path() -> tuple[Simulation, np.ndarray]:
    return run_cross("path")


def test_leader_crab_converges_to_asin_of_the_cross_current_over_surge(cross_path) -> None:
    """Heading north at u = 0.5 m/s in 0.1 m/s toward east: the crab is -asin(0.1 / 0.5) =
    -11.5 deg; the leader's estimate is within 0.5 deg of it after 300 s, and so is the
    mean of its true heading over the last 100 s (the path heads 0); over ground it moves
    at u cos(crab) = 0.49 m/s."""
    sim, truth = cross_path
    expected = -math.asin(0.1 / 0.5)
    for i, leader in sim.leaders.items():
        assert leader.crab() == pytest.approx(expected, abs=0.5 * DEG), i
        assert float(np.mean(last(truth, f"psi{i}"))) == pytest.approx(expected, abs=0.5 * DEG)
        assert speed_north(truth, i) == pytest.approx(0.5 * math.cos(expected), abs=0.005)


def test_the_replies_carry_the_crab_to_the_follower(cross_path) -> None:
    """Each leader's last reply (the real frame, through the channel) carried its crab, to
    the byte's 0.25 deg."""
    f = cross_path[0].follower
    expected = -math.asin(0.1 / 0.5)
    assert sorted(f.leader_crabs) == [2, 3]
    for _, crab in f.leader_crabs.values():
        assert crab == pytest.approx(expected, abs=0.5 * DEG + CRAB_STEP)
        assert round(crab / CRAB_STEP) * CRAB_STEP == pytest.approx(crab)


def test_speed_over_ground_raises_the_surge_to_hold_the_planned_speed() -> None:
    """With speed_over_ground the leader's water speed is about sqrt(0.5^2 + 0.1^2) (the
    coordination's correction aside): it keeps 0.5 m/s over ground along its path, with
    the crab -asin(0.1 / 0.51)."""
    sim, truth = run_cross("path", speed_over_ground=True)
    u = math.hypot(0.5, 0.1)
    for i, leader in sim.leaders.items():
        assert float(np.mean(last(truth, f"u{i}"))) == pytest.approx(u, abs=0.005)
        assert speed_north(truth, i) == pytest.approx(0.5, abs=0.005)
        assert leader.crab() == pytest.approx(-math.asin(0.1 / leader.u_ref), abs=0.5 * DEG)


def test_a_heading_leader_sends_no_crab() -> None:
    """piggyback 'heading' (the paper): its compass heading has the crab; the crab byte
    stays 0, so the paper's frames are those of before."""
    sim, _ = run_cross("heading")
    assert all(crab == 0.0 for _, crab in sim.follower.leader_crabs.values())


def test_a_path_leader_s_reply_frame_holds_its_crab() -> None:
    """One tick on a path heading north in a known current estimate: the reply's crab."""
    leader = Leader(LeaderCoreConfig(piggyback="path"), 2, Path([Line((0.0, 0.0), (200.0, 0.0))]),
                    lateral=-5.0, v_d=0.5, neighbours=(3,))
    for k in range(302):  # 0.1 m/s toward east seen by GNSS while heading north at 0.5 m/s
        leader.on_sensors(NavSample(t=0.1 * k, heading=0.0, yaw_rate=0.0, surge=0.5,
                                    x=20.0 + 0.05 * k, y=-5.0 + 0.01 * k))
        leader.tick(0.1 * k)
        assert (leader.crab() == 0.0) == (k < 301)  # 30 s of samples (from the 2nd tick)
    assert leader.current.current == pytest.approx((0.0, 0.1))
    follower = AcousticCodec(1, known_systems=(2,))
    (tx,) = leader.on_packet(30.2, 30.2, follower.encode(RangePing(src=1, target=2, seq=7)))
    (reply,) = follower.decode(tx.build(tx.t_send))
    # the crab at the speed through the water that makes the planned 0.5 m/s over ground
    assert reply.crab == pytest.approx(-math.asin(0.1 / math.hypot(0.5, 0.1)),
                                       abs=CRAB_STEP / 2)


def test_a_paused_leader_sends_the_crab_of_the_formation_speed() -> None:
    """Paused, the leader's own surge reference is 0, at which any current across would
    be a crab of 90 deg: the reply carries the crab at the formation's planned speed."""
    leader = Leader(LeaderCoreConfig(piggyback="path"), 2, Path([Line((0.0, 0.0), (200.0, 0.0))]),
                    lateral=-5.0, v_d=0.5, neighbours=(3,))
    for k in range(302):
        leader.on_sensors(NavSample(t=0.1 * k, heading=0.0, yaw_rate=0.0, surge=0.5,
                                    x=20.0 + 0.05 * k, y=-5.0 + 0.01 * k))
        leader.tick(0.1 * k)
    moving = leader.crab()
    leader.u_ref = 0.0  # what a paused leader's tick leaves
    assert leader.crab() == moving == pytest.approx(-math.asin(0.1 / math.hypot(0.5, 0.1)))


def test_a_leader_on_a_turn_holds_its_current_estimate() -> None:
    """On an arc of its path the leader's sway would read as current: no sample is used
    (a whole circle: no estimate at all, so no crab)."""
    circle = Path([Arc(center=(0.0, 0.0), radius=50.0, start_angle=0.0, sweep=2 * math.pi)])
    leader = Leader(LeaderCoreConfig(piggyback="path"), 3, circle, lateral=0.0, v_d=0.5,
                    neighbours=(2,))
    for k in range(50):
        leader.on_sensors(NavSample(t=0.1 * k, heading=0.5 * math.pi, yaw_rate=0.01,
                                    surge=0.5, x=50.0, y=0.07 * k))
        leader.tick(0.1 * k)
    assert leader.gamma_own is not None
    assert leader.current.current is None and leader.crab() == 0.0


# --- the follower core -------------------------------------------------------------------------
def test_current_feedforward_choices_and_what_they_need() -> None:
    assert FollowerConfig().current_feedforward == "off"
    assert FollowerConfig(current_feedforward=False).current_feedforward == "off"
    joint = dict(estimator="joint", speed_prior=0.5)
    assert FollowerConfig(current_feedforward=True, **joint).current_feedforward == "joint"
    assert FollowerConfig(current_feedforward="leaders").current_feedforward == "leaders"
    with pytest.raises(ValueError, match="current_feedforward 'joint' needs estimator"):
        FollowerConfig(current_feedforward="joint")
    with pytest.raises(ValueError, match="current_feedforward 'leaders' needs heading_source"):
        FollowerConfig(current_feedforward="leaders", heading_source="ranges")
    with pytest.raises(ValueError):
        FollowerConfig(current_feedforward="on")


def answered(cfg: FollowerConfig, crabs: dict[int, float], t_end: float = 8.0) -> Follower:
    """A follower ticked at 10 Hz up to ``t_end`` whose pings leader ``i`` answers with
    13 m, heading north and the crab ``crabs[i]`` (unanswered if not in ``crabs``)."""
    f = Follower(cfg)
    codecs = {i: AcousticCodec(i, known_systems=(1,)) for i in (2, 3)}
    due: list[tuple[float, float, bytes]] = []
    for k in range(round(t_end * 10) + 1):
        t = k / 10.0
        for item in [x for x in due if x[0] <= t + 1e-9]:
            due.remove(item)
            f.on_packet(t, item[1], item[2])
        f.on_sensors(NavSample(t, 0.0, 0.0, 0.5))
        for tx in f.tick(t).acoustic:
            (ping,) = AcousticCodec(9, known_systems=(1,)).decode(tx.build(tx.t_send))
            if ping.target in crabs:
                t_rx = tx.t_send + 0.4 + 2 * 13.0 / 1500.0
                frame = codecs[ping.target].encode(
                    RangeReply(ping.target, 1, ping.seq, 0.0, crabs[ping.target]))
                due.append((t_rx + 0.3, t_rx, frame))
    return f


def test_leaders_feedforward_steers_the_mean_of_the_fresh_crabs() -> None:
    """Both leaders' crabs in: the heading reference is the paper's law (delta 0: psi_f)
    plus their mean; the crab of a leader silent for longer than crab_max_age is dropped;
    none fresh, no crab; 'off' ignores them."""
    c2, c3 = -10.0 * DEG, -12.0 * DEG
    cfg = FollowerConfig(current_feedforward="leaders", crab_max_age=5.0)
    f = answered(cfg, {2: c2, 3: c3})
    assert f._crab(0.1, 8.0, 0.0) == pytest.approx(0.5 * (c2 + c3), abs=CRAB_STEP)
    assert f.formation.psi_ref == pytest.approx(0.5 * (c2 + c3), abs=CRAB_STEP)
    t2, _ = f.leader_crabs[2]
    t3, _ = f.leader_crabs[3]
    assert f._crab(0.1, t2 + 5.5, 0.0) == pytest.approx(c3, abs=CRAB_STEP / 2)  # 2 stale
    assert f._crab(0.1, max(t2, t3) + 5.5, 0.0) == 0.0
    off = answered(FollowerConfig(), {2: c2, 3: c3})
    assert off._crab(0.1, 8.0, 0.0) == 0.0
    assert off.formation.psi_ref == pytest.approx(0.0, abs=1e-9)


def test_leaders_feedforward_is_limited_by_max_crab_deg() -> None:
    cfg = FollowerConfig(current_feedforward="leaders", max_crab_deg=5.0)
    f = answered(cfg, {2: 20.0 * DEG, 3: 20.0 * DEG})
    assert f._crab(0.1, 8.0, 0.0) == pytest.approx(5.0 * DEG)
