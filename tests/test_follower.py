"""The follower core through its event interface, as a shell drives it (no world, no physics).

A small shell (:class:`Shell`) plays the leaders' side with real codecs: it ticks the core at
10 Hz, carries out its acoustic transmissions (``build(t_tx)`` at the transmit start), and
answers chosen pings with real MEDUSA_RANGE_REPLY frames whose reception start is set so that
the two-way range is exactly the one asked for:

    t_rx = t_tx + turnaround + 2 r / c      <=>      r = c ((t_rx - t_tx) - turnaround) / 2

Expected values come from the formulas of the paper and the docstrings (formation.py: eps =
(z2 + z3)/2 - d, delta = z3 - z2, v = Ksp eps + xi, xi' = Ki eps, psi = psi_f + (pi/2)
sat(Khp delta) [- atan2(omega L, xi)]), evaluated by hand on the chosen ranges; the speed
law is integrated forward (Euler): v_k = Ksp eps_k + xi_k, then xi_k+1 = xi_k + Ki eps_k dt.
A hybrid filter's first update sets its state to the measurement with zero rate, so after
one range per leader the continuous estimates are exactly the ranges sent. Times in s,
ranges in m, headings in rad (NED, clockwise from north).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pytest

from medusa_onboard.acoustics.messages import HEADING_STEP, AcousticCodec, RangePing, RangeReply
from medusa_onboard.guidance.paths import Arc, Line, Path
from medusa_onboard.roles.core_io import NavSample, TickOutput
from medusa_onboard.roles.estimate_ranges import RangeFiltersEstimate
from medusa_onboard.roles.follower import Follower
from medusa_onboard.roles.follower_config import FollowerConfig

C = 1500.0  # RangingConfig.sound_speed default [m/s]
TURN = 0.4  # RangingConfig.turnaround default [s]
SLOT = 2.0  # RangingConfig.slot default [s]
D = 13.0  # FollowerConfig.d default [m]
KSP, KI = 0.12, 0.004  # FormationGains defaults [1/s], [1/s^2]
L = math.sqrt(3.0) / 2.0 * D  # goal point behind the leaders' midpoint [m]
EAST = 64 * HEADING_STEP  # pi/2, exactly representable in the heading byte [rad]


@dataclass
class Ping:
    t_tx: float  # transmit start the core was told [s]
    msg: RangePing


MODE_TIMING = {"degraded_after": 30.0, "lost_after": 60.0, "lost_action": "stop",
               "degraded_speed_factor": 0.6}


@dataclass
class Shell:
    """Drives one :class:`Follower` like sitl/simulate.py: each 10 Hz frame, the deliveries
    due by the frame time ``t`` (handed over with that ``t``), then sensors and a tick;
    transmissions start at their ``t_send`` (plus ``tx_delay``)."""

    follower: Follower
    heading: float = EAST  # follower's own heading [rad]
    surge: float = 0.0  # follower's surge speed [m/s]
    tx_delay: float = 0.0  # modem start delay after t_send [s]
    k: int = 0  # next tick index (t = k / 10 s)
    pings: list[Ping] = field(default_factory=list)
    outputs: dict[float, TickOutput] = field(default_factory=dict)
    _due: list[tuple[float, float, bytes]] = field(default_factory=list)
    _codecs: dict[int, AcousticCodec] = field(default_factory=dict)

    @classmethod
    def of(cls, **cfg: object) -> Shell:
        """A follower of ``cfg``; its modes on :data:`MODE_TIMING` unless ``modes`` says
        otherwise (round numbers far apart, so each test's timeline is easy to follow)."""
        modes = {**MODE_TIMING, **cfg.pop("modes", {})}  # type: ignore[dict-item]
        return cls(Follower(FollowerConfig(**cfg, modes=modes)))

    def codec(self, leader: int) -> AcousticCodec:
        if leader not in self._codecs:
            self._codecs[leader] = AcousticCodec(leader, known_systems=(1,))
        return self._codecs[leader]

    def run_until(self, t_end: float) -> None:
        """Tick at 10 Hz up to and including ``t_end`` [s]."""
        while self.k / 10.0 <= t_end + 1e-9:
            self.step(self.k / 10.0)
            self.k += 1

    def step(self, t: float) -> TickOutput:
        for item in sorted(x for x in self._due if x[0] <= t + 1e-9):
            self._due.remove(item)
            self.follower.on_packet(t, item[1], item[2])
        self.follower.on_sensors(NavSample(t, self.heading, 0.0, self.surge))
        out = self.follower.tick(t)
        for tx in out.acoustic:
            t_tx = tx.t_send + self.tx_delay
            frame = tx.build(t_tx)
            (msg,) = AcousticCodec(9, known_systems=(1,)).decode(frame)
            assert isinstance(msg, RangePing)
            self.pings.append(Ping(t_tx, msg))
        self.outputs[t] = out
        return out

    def reply_frame(self, ping: Ping, heading: float, src: int | None = None,
                    seq: int | None = None, target: int = 1) -> bytes:
        src = ping.msg.target if src is None else src
        seq = ping.msg.seq if seq is None else seq
        return self.codec(src).encode(RangeReply(src, target, seq, heading))

    def answer(self, ping: Ping, r: float, heading: float = EAST, delay: float = 0.3,
               **kw: object) -> float:
        """Schedule the reply to ``ping`` that measures ``r`` [m]; it is due ``delay`` [s]
        after its reception start (the core gets it on the next tick). Returns t_rx [s]."""
        t_rx = ping.t_tx + TURN + 2.0 * r / C
        self._due.append((t_rx + delay, t_rx, self.reply_frame(ping, heading, **kw)))
        return t_rx

    def deliver(self, t: float, t_rx: float, frame: bytes) -> None:
        self._due.append((t, t_rx, frame))

    def est(self, t: float) -> dict[str, float]:
        return self.follower.estimates(t)


def both_ranges(sh: Shell, r2: float, r3: float, heading: float = EAST) -> float:
    """Answer the first ping of each leader (t = 0 s and 2 s); returns when both are in."""
    sh.run_until(0.0)
    sh.answer(sh.pings[0], r2, heading)
    sh.run_until(SLOT)
    return tick_after(sh.answer(sh.pings[1], r3, heading) + 0.3)  # tick it arrives on [s]


def angle(a: float) -> float:
    """``a`` wrapped to [-pi, pi] [rad], for comparing headings."""
    return math.remainder(a, 2.0 * math.pi)


def tick_after(t: float) -> float:
    """The first 10 Hz tick time at or after ``t``."""
    return math.ceil(t * 10.0 - 1e-9) / 10.0


# --- ping schedule ----------------------------------------------------------------------------


def test_pings_alternate_leaders_2_then_3_one_per_slot() -> None:
    sh = Shell.of()
    sh.run_until(10.0)
    got = [(p.t_tx, p.msg.src, p.msg.target, p.msg.seq) for p in sh.pings]
    assert got == [(2.0 * k, 1, 2 if k % 2 == 0 else 3, k + 1) for k in range(6)]
    # every other tick sends nothing
    assert sum(len(o.acoustic) for o in sh.outputs.values()) == 6


def test_missed_slots_are_skipped_not_sent_in_a_burst() -> None:
    sh = Shell.of()
    sh.step(0.0)  # slot 0 (0 s): leader 2
    sh.step(7.0)  # late by 5 s: slots 1, 2 (2 s, 4 s) missed; slot 3 (6 s) -> leader 3
    sh.step(7.5)
    sh.step(8.0)  # slot 4 -> leader 2
    assert [(p.t_tx, p.msg.target) for p in sh.pings] == [(0.0, 2), (7.0, 3), (8.0, 2)]


def test_range_is_timed_from_the_actual_transmit_start() -> None:
    """build(t_tx) tells the core when the modem really started: a ping that leaves 0.05 s
    after t_send gives r = c ((t_rx - t_tx) - turnaround) / 2 from that later t_tx."""
    sh = Shell.of()
    sh.tx_delay = 0.05
    sh.run_until(0.0)
    assert sh.pings[0].t_tx == 0.05
    t_rx = sh.answer(sh.pings[0], 20.0)  # from the true t_tx: 20 m
    sh.run_until(1.0)
    (ev,) = sh.follower.drain_events()
    assert ev.measurement.range == pytest.approx(20.0, abs=1e-9)
    assert ev.measurement.t_mid == pytest.approx(0.5 * (0.05 + t_rx), abs=1e-12)
    assert sh.est(1.0)["z2_hat"] == pytest.approx(20.0, abs=1e-9)


# --- first ranges -----------------------------------------------------------------------------


def test_thrusters_off_until_both_leaders_ranged_then_the_papers_laws() -> None:
    sh = Shell.of()
    sh.run_until(1.5)
    assert all(o.cmd_port == 0.0 and o.cmd_stbd == 0.0 for o in sh.outputs.values())
    assert math.isnan(sh.est(1.5)["z2_hat"])
    # the first range of leader 2 (15 m) initialises its filter exactly; leader 3 unknown yet
    sh.answer(sh.pings[0], 15.0)
    sh.run_until(2.5)
    e = sh.est(2.5)
    assert e["z2_hat"] == pytest.approx(15.0, abs=1e-9) and math.isnan(e["z3_hat"])
    assert e["psi_f_hat"] == pytest.approx(EAST, abs=1e-12)  # the piggybacked heading
    assert all(o.cmd_port == 0.0 and o.cmd_stbd == 0.0 for o in sh.outputs.values())
    # leader 3 at 17 m: eps = (15 + 17)/2 - 13 = 3, delta = 17 - 15 = 2
    t3 = tick_after(sh.answer(sh.pings[1], 17.0) + 0.3)
    sh.run_until(t3)
    e = sh.est(t3)
    assert e["z3_hat"] == pytest.approx(17.0, abs=1e-9)
    assert e["eps_hat"] == pytest.approx(3.0, abs=1e-9)
    assert e["delta_hat"] == pytest.approx(2.0, abs=1e-9)
    assert e["xi"] == 0.0  # first step: no time integrated yet
    assert e["v_ref"] == pytest.approx(KSP * 3.0, abs=1e-9)
    # delta > 0: leader 3 (starboard) farther -> turn to starboard by (pi/2) sat(0.25 * 2)
    assert e["psi_ref"] == pytest.approx(EAST + math.pi / 4, abs=1e-9)
    out = sh.outputs[t3]
    assert out.cmd_port + out.cmd_stbd > 0.0  # thrust ahead towards v_ref = 0.36 m/s
    # next tick: xi integrates Ki eps dt
    sh.run_until(t3 + 0.1)
    assert sh.est(t3 + 0.1)["xi"] == pytest.approx(KI * 3.0 * 0.1, rel=1e-9)


# --- switches -----------------------------------------------------------------------------------


@pytest.mark.parametrize(("khp", "offset"), [(0.25, math.pi / 4), (0.1, 0.1 * math.pi),
                                             (1.0, math.pi / 2)])
def test_khp_sets_the_heading_offset_inside_the_saturation(khp: float, offset: float) -> None:
    """psi_ref = psi_f + (pi/2) sat(Khp delta) with delta = 2 m: pi/4, pi/10, saturated pi/2."""
    sh = Shell.of(formation={"khp": khp})
    t = both_ranges(sh, 14.0, 16.0)
    sh.run_until(t)
    assert sh.est(t)["delta_hat"] == pytest.approx(2.0, abs=1e-9)
    assert angle(sh.est(t)["psi_ref"] - (EAST + offset)) == pytest.approx(0.0, abs=1e-9)


def test_negative_delta_turns_to_port() -> None:
    sh = Shell.of()
    t = both_ranges(sh, 16.0, 14.0)
    sh.run_until(t)
    assert sh.est(t)["psi_ref"] == pytest.approx(EAST - math.pi / 4, abs=1e-9)


@pytest.mark.parametrize(("use", "xi0"), [(True, 0.5), (False, 0.2)])
def test_use_speed_prior_starts_xi_at_the_planned_speed(use: bool, xi0: float) -> None:
    sh = Shell.of(speed_prior=0.5, use_speed_prior=use, formation={"xi_initial": 0.2})
    assert sh.est(0.0)["xi"] == xi0
    t = both_ranges(sh, 14.0, 14.0)  # eps = 1 m
    sh.run_until(t)
    assert sh.est(t)["v_ref"] == pytest.approx(KSP * 1.0 + xi0, abs=1e-9)


def turning_shell(step_bytes: int, **cfg: object) -> Shell:
    """Leaders at 13 m (eps = delta = 0) reporting a heading that grows by ``step_bytes``
    heading steps per reply (one reply every 2 s)."""
    sh = Shell.of(**cfg)
    for k in range(6):
        sh.run_until(SLOT * k)
        sh.answer(sh.pings[k], 13.0, heading=(k * step_bytes % 256) * HEADING_STEP)
    sh.run_until(SLOT * 6 - 0.5)
    return sh


@pytest.mark.parametrize("step_bytes", [2, 40])
def test_turn_feedforward_adds_the_rigid_formation_angle(step_bytes: int) -> None:
    """psi_ref(on) - psi_ref(off) = -sat(atan2(omega_hat L, xi), 30 deg); omega_hat is the
    heading filter's rate, L = sqrt(3)/2 d. 2 steps per 2 s (1.4 deg/s) stays inside the
    30 deg limit, 40 steps (28 deg/s) saturates at it."""
    cfg = {"speed_prior": 0.5, "use_speed_prior": True}
    on = turning_shell(step_bytes, formation={"turn_feedforward": True}, **cfg)
    off = turning_shell(step_bytes, **cfg)
    t = SLOT * 6 - 0.5
    omega = on.follower.heading_filter.estimate(t)[1]
    assert omega > 0.0  # the leaders turn clockwise
    xi = on.est(t)["xi"]
    assert xi == off.est(t)["xi"] == pytest.approx(0.5, abs=1e-12)  # eps = 0: xi stays
    want = min(math.atan2(omega * L, xi), math.radians(30.0))
    if step_bytes == 40:
        assert want == math.radians(30.0)
    else:
        assert want < math.radians(30.0)
    diff = angle(on.est(t)["psi_ref"] - off.est(t)["psi_ref"])
    assert diff == pytest.approx(-want, abs=1e-9)
    assert off.est(t)["psi_ref"] == pytest.approx(off.est(t)["psi_f_hat"], abs=1e-12)


def test_turn_feedforward_is_off_while_xi_is_near_zero() -> None:
    """The feed-forward needs a formation speed estimate xi > 0.05 m/s."""
    on = turning_shell(40, formation={"turn_feedforward": True})  # xi starts at 0
    t = SLOT * 6 - 0.5
    assert on.est(t)["xi"] == pytest.approx(0.0, abs=1e-12)
    assert on.est(t)["psi_ref"] == pytest.approx(on.est(t)["psi_f_hat"], abs=1e-12)


def test_heading_source_ranges_ignores_the_piggybacked_heading() -> None:
    """Range-only heading (paper II-D) with equal ranges z2 = z3 = d (theta2 = theta3 = 60
    deg), zero range rates and xi = v: psi_f^2 = asin(sin 60) - 60 + psi = psi, psi_f^3 =
    asin(-sin 60) + 60 + psi = psi, so the formation heading is the follower's own heading,
    whatever the leaders report."""
    cfg = {"speed_prior": 0.5, "use_speed_prior": True}
    own = 0.3
    for source, want in (("ranges", own), ("piggyback", EAST)):
        sh = Shell.of(heading_source=source, **cfg)
        sh.heading, sh.surge = own, 0.5
        t = both_ranges(sh, D, D, heading=EAST)
        sh.run_until(t)
        assert sh.est(t)["psi_f_hat"] == pytest.approx(want, abs=1e-9), source
        assert sh.est(t)["psi_ref"] == pytest.approx(want, abs=1e-9), source


def test_latency_compensation_dates_the_range_at_the_exchange_midpoint() -> None:
    """On: the range is fused at t_mid = (t_tx + t_rx)/2 and the heading at t_rx; off: both
    when the reply is delivered."""
    for comp in (True, False):
        sh = Shell.of(latency_compensation=comp)
        sh.run_until(0.0)
        t_rx = sh.answer(sh.pings[0], 15.0, delay=0.3)  # t_tx = 0
        t_dlv = tick_after(t_rx + 0.3)
        sh.run_until(t_dlv)
        (ev,) = sh.follower.drain_events()
        assert ev.t == t_dlv and ev.measurement.t_mid == pytest.approx(0.5 * t_rx, abs=1e-12)
        f = sh.follower
        assert f.estimate.range_filters[2].t_last == pytest.approx(0.5 * t_rx if comp else t_dlv)
        assert f.heading_filter.t_last == pytest.approx(t_rx if comp else t_dlv)


def two_ranges_of_leader_2(**cfg: object) -> tuple[Shell, float]:
    """Leader 2 at 14 m then 15 m (t_tx 0 and 4 s), leader 3 at 14 m. Returns the shell and
    the tick [s] on which the last range of leader 2 arrived (its filter's update time)."""
    sh = Shell.of(**cfg)
    sh.run_until(0.0)
    sh.answer(sh.pings[0], 14.0)
    sh.run_until(SLOT)
    sh.answer(sh.pings[1], 14.0)
    sh.run_until(2 * SLOT)
    t_last = tick_after(sh.answer(sh.pings[2], 15.0) + 0.3)
    sh.run_until(t_last)
    assert sh.follower.estimate.range_filters[2].t_last == t_last
    return sh, t_last


@pytest.mark.parametrize("horizon", [6.0, math.inf])
def test_rate_horizon_limits_the_extrapolation(horizon: float) -> None:
    """z_hat(t) = z(t_last) + rate * min(t - t_last, rate_horizon)."""
    sh, t_last = two_ranges_of_leader_2(range_filter={"rate_horizon": horizon})
    z0 = sh.est(t_last)["z2_hat"]
    rate = sh.follower.estimate.range_filters[2].estimate(t_last)[1]
    assert rate > 0.0  # the range grew from 14 to 15 m
    for dt in (3.0, 6.0, 20.0):
        want = z0 + rate * min(dt, horizon)
        assert sh.est(t_last + dt)["z2_hat"] == pytest.approx(want, abs=1e-9)
    sh.run_until(t_last + 20.0)  # no more replies; the law acts on the extrapolation
    e = sh.est(t_last + 20.0)
    assert e["eps_hat"] == pytest.approx(0.5 * (e["z2_hat"] + e["z3_hat"]) - D, abs=1e-9)


def test_stale_ranges_coast_with_the_formation_then_resume() -> None:
    """stale_after: once a range is older than that the follower moves with the formation
    (v = xi, psi = psi_f_hat, integrator frozen); fresh ranges of both leaders resume the
    law. 10.05 s keeps the switch between two 10 Hz ticks."""
    sh = Shell.of(stale_after=10.05)
    t0 = both_ranges(sh, 14.0, 16.0)  # eps = 2, delta = 2; leader 2's range arrived at 0.8 s
    assert sh.follower.estimate.range_filters[2].t_last == 0.8 and t0 == 2.8
    sh.run_until(10.8)  # 10.8 - 0.8 = 10 s <= 10.05 s: not stale yet
    e = sh.est(10.8)
    assert e["xi"] == pytest.approx(KI * 2.0 * (10.8 - t0), rel=1e-9)
    assert e["v_ref"] == pytest.approx(KSP * 2.0 + KI * 2.0 * (10.7 - t0), abs=1e-9)
    assert e["psi_ref"] == pytest.approx(EAST + math.pi / 4, abs=1e-9)
    sh.run_until(30.0)  # stale from 10.9 s on
    e = sh.est(30.0)
    assert e["xi"] == pytest.approx(KI * 2.0 * (10.8 - t0), rel=1e-9)  # frozen since 10.8 s
    assert e["v_ref"] == e["xi"]
    assert e["psi_ref"] == pytest.approx(EAST, abs=1e-12)  # no delta correction
    assert sh.outputs[30.0].cmd_port + sh.outputs[30.0].cmd_stbd > 0.0  # still moving
    xi_frozen = e["xi"]
    # pings at 32 s (leader 2) and 34 s (leader 3); the same ranges keep the estimates exact
    sh.run_until(32.0)
    assert sh.pings[-1].msg.target == 2
    sh.answer(sh.pings[-1], 14.0)
    sh.run_until(34.0)
    assert sh.pings[-1].msg.target == 3
    t_fresh = tick_after(sh.answer(sh.pings[-1], 16.0) + 0.3)
    sh.run_until(t_fresh - 0.1)
    assert sh.est(t_fresh - 0.1)["xi"] == xi_frozen  # leader 3 still stale: coasting
    sh.run_until(t_fresh)
    e = sh.est(t_fresh)
    assert e["xi"] == pytest.approx(xi_frozen + KI * 2.0 * 0.1, rel=1e-9)
    assert e["v_ref"] == pytest.approx(KSP * 2.0 + xi_frozen, abs=1e-9)
    assert e["psi_ref"] == pytest.approx(EAST + math.pi / 4, abs=1e-9)


def test_without_stale_after_the_law_keeps_acting_on_the_prediction() -> None:
    sh = Shell.of()  # stale_after = inf (the paper)
    t0 = both_ranges(sh, 14.0, 16.0)
    sh.run_until(30.0)
    e = sh.est(30.0)
    assert e["xi"] == pytest.approx(KI * 2.0 * (30.0 - t0), rel=1e-9)
    assert e["v_ref"] == pytest.approx(KSP * 2.0 + KI * 2.0 * (29.9 - t0), abs=1e-9)
    assert e["psi_ref"] == pytest.approx(EAST + math.pi / 4, abs=1e-9)


# --- the ranging master's handling of bad replies -------------------------------------------


def first_ping(**cfg: object) -> Shell:
    sh = Shell.of(**cfg)
    sh.run_until(0.0)
    return sh


def ranges_received(sh: Shell) -> list[float]:
    return [ev.measurement.range for ev in sh.follower.drain_events()]


def test_the_same_frame_twice_is_one_range() -> None:
    sh = first_ping()
    p = sh.pings[0]
    frame = sh.reply_frame(p, EAST)
    t_rx = TURN + 2 * 15.0 / C
    sh.deliver(0.7, t_rx, frame)
    sh.deliver(0.8, t_rx, frame)  # a modem retransmission: same MAVLink packet seq
    sh.run_until(1.0)
    assert ranges_received(sh) == [pytest.approx(15.0, abs=1e-9)]
    assert sh.follower.codec.stats.duplicates == 1


def test_a_second_reply_to_an_answered_ping_is_stale() -> None:
    sh = first_ping()
    p = sh.pings[0]
    sh.answer(p, 15.0, delay=0.3)
    sh.answer(p, 18.0, delay=0.4)  # re-encoded: a new frame, same ranging seq
    sh.run_until(1.0)
    assert ranges_received(sh) == [pytest.approx(15.0, abs=1e-9)]
    assert sh.follower.ranging.stats.stale == 1
    assert sh.est(1.0)["z2_hat"] == pytest.approx(15.0, abs=1e-9)


def test_a_reply_to_an_older_ping_is_stale_and_the_current_one_still_counts() -> None:
    sh = first_ping()
    sh.run_until(SLOT)  # ping 1 (leader 2) unanswered and expired; ping 2 to leader 3 out
    old, cur = sh.pings
    assert sh.follower.ranging.stats.timeouts == 1
    # leader 2's belated answer to ping 1 arrives during leader 3's slot (out of order)
    sh.deliver(2.2, 2.1, sh.reply_frame(old, EAST))
    sh.answer(cur, 16.0)
    sh.run_until(3.0)
    assert ranges_received(sh) == [pytest.approx(16.0, abs=1e-9)]
    assert sh.follower.ranging.stats.stale == 1
    assert math.isnan(sh.est(3.0)["z2_hat"])
    assert sh.est(3.0)["z3_hat"] == pytest.approx(16.0, abs=1e-9)


@pytest.mark.parametrize("kw", [{"src": 3}, {"seq": 7}, {"target": 4}])
def test_a_reply_that_does_not_match_the_ping_is_stale(kw: dict) -> None:
    """Wrong responder (3 answers a ping to 2), wrong sequence, or addressed to another
    vehicle: no range."""
    sh = first_ping()
    sh.answer(sh.pings[0], 15.0, **kw)
    sh.run_until(1.0)
    assert ranges_received(sh) == []
    assert sh.follower.ranging.stats.stale == 1
    assert math.isnan(sh.est(1.0)["z2_hat"]) and math.isnan(sh.est(1.0)["z3_hat"])


def test_a_reply_later_than_the_timeout_is_no_range() -> None:
    """reply_timeout = 1.9 s after the ping's transmit start."""
    sh = first_ping()
    sh.deliver(1.95, 1.95, sh.reply_frame(sh.pings[0], EAST))  # 1.95 s > 1.9 s
    sh.run_until(1.9)
    assert ranges_received(sh) == [] and sh.follower.ranging.stats.stale == 0
    sh.run_until(2.0)
    assert ranges_received(sh) == []
    st = sh.follower.ranging.stats
    assert st.stale == 1 and st.timeouts == 1 and st.ok == 0


def test_a_reply_within_the_timeout_but_too_far_is_invalid() -> None:
    sh = first_ping()
    t_rx = 1.85  # r = 1500 (1.85 - 0.4) / 2 = 1087.5 m > max_range 500 m: invalid
    sh.deliver(1.86, t_rx, sh.reply_frame(sh.pings[0], EAST))
    sh.run_until(1.9)
    assert ranges_received(sh) == [] and sh.follower.ranging.stats.invalid == 1
    sh2 = first_ping(ranging={"max_range": 1100.0})
    sh2.deliver(1.86, t_rx, sh2.reply_frame(sh2.pings[0], EAST))
    sh2.run_until(1.9)
    assert ranges_received(sh2) == [pytest.approx(C * (t_rx - TURN) / 2, abs=1e-9)]


def test_a_reply_before_the_turnaround_is_an_invalid_range() -> None:
    sh = first_ping()
    sh.deliver(0.5, 0.3, sh.reply_frame(sh.pings[0], EAST))  # 0.3 s < 0.4 s: r < 0
    sh.run_until(1.0)
    assert ranges_received(sh) == []
    assert sh.follower.ranging.stats.invalid == 1


def test_a_range_older_than_its_filter_is_refused_and_counted() -> None:
    """A shell that hands deliveries over out of time order: the filter keeps its state and
    the core counts the range as out of order instead of failing."""
    sh = first_ping()
    sh.answer(sh.pings[0], 15.0)  # arrives on the 0.8 s tick
    sh.run_until(2 * SLOT)
    p3 = sh.pings[2]  # leader 2 again, at 4 s
    t_rx = p3.t_tx + TURN + 2 * 18.0 / C
    sh.follower.on_packet(0.5, t_rx, sh.reply_frame(p3, EAST))  # handed over as of 0.5 s
    assert sh.follower.out_of_order == 1
    assert sh.follower.ranging.stats.ok == 2  # a valid exchange, refused by the filter
    assert sh.est(4.5)["z2_hat"] == pytest.approx(15.0, abs=1e-9)


# --- joint estimator ---------------------------------------------------------------------------


def test_joint_estimator_needs_the_piggyback_heading_and_the_planned_speed() -> None:
    with pytest.raises(ValueError, match="speed_prior"):
        FollowerConfig(estimator="joint")
    with pytest.raises(ValueError, match="piggyback"):
        FollowerConfig(estimator="joint", speed_prior=0.5, heading_source="ranges")
    assert isinstance(Follower(FollowerConfig()).estimate, RangeFiltersEstimate)  # the paper's


def test_joint_estimator_gives_the_ranges_and_gates_an_outlier() -> None:
    """estimator = "joint": thrusters off until the first range; from it the prior and dead
    reckoning give both ranges, and the follower coasts with the formation (speed xi) while
    the other leader is not heard yet; then z2_hat, z3_hat are the joint filter's predicted
    ranges (both d for exact ranges d at the goal prior, the follower keeping station at
    v_f), the law runs on them, and a range 6 m too long is rejected in the range log while
    the estimates stay put."""
    sh = Shell.of(estimator="joint", speed_prior=0.5, use_speed_prior=True,
                  robust_start={"enabled": False})  # the goal prior at the first range
    sh.surge = 0.5  # heading EAST with the leaders: station keeping
    sh.run_until(0.0)
    t1 = tick_after(sh.answer(sh.pings[0], D, EAST) + 0.3)  # leader 2's range is in
    sh.run_until(t1 - 0.1)
    assert math.isnan(sh.est(t1 - 0.1)["z2_hat"])
    assert all(o.cmd_port == 0.0 and o.cmd_stbd == 0.0 for o in sh.outputs.values())
    sh.run_until(t1)
    joint = sh.follower.estimate.joint
    assert joint is not None and joint.ready and joint.t_fused(3) is None
    assert sh.est(t1)["z3_hat"] == pytest.approx(D, abs=0.05)  # from the prior
    coasting = sh.outputs[t1]
    assert coasting.cmd_port + coasting.cmd_stbd > 0.0
    sh.run_until(SLOT)
    t = tick_after(sh.answer(sh.pings[1], D, EAST) + 0.3)
    sh.run_until(t)
    e = sh.est(t)
    assert (e["z2_hat"], e["z3_hat"]) == pytest.approx(joint.ranges(t), abs=1e-12)
    assert (e["z2_hat"], e["z3_hat"]) == pytest.approx((D, D), abs=0.05)
    assert e["eps_hat"] == pytest.approx(0.5 * (e["z2_hat"] + e["z3_hat"]) - D, abs=1e-12)
    out = sh.outputs[t]
    assert out.cmd_port + out.cmd_stbd > 0.0  # v_ref ~ xi = 0.5 m/s
    assert [ev.accepted for ev in sh.follower.drain_events()] == [True, True]
    sh.run_until(2 * SLOT)
    sh.answer(sh.pings[2], D + 6.0)  # multipath
    sh.run_until(2 * SLOT + 1.5)
    (ev,) = sh.follower.drain_events()
    assert ev.measurement.range == pytest.approx(D + 6.0, abs=1e-9) and not ev.accepted
    assert sh.est(2 * SLOT + 1.5)["z2_hat"] == pytest.approx(D, abs=0.1)
    assert joint.stats.rejected == 1


# --- formation heading from the planned path ---------------------------------------------------


def east_then_turn() -> Path:
    """100 m east, then a clockwise quarter circle of radius 20 m (to heading south)."""
    return Path([Line((0.0, 0.0), (0.0, 100.0)),
                 Arc((-20.0, 100.0), 20.0, start_angle=0.0, sweep=0.5 * math.pi)])


def test_formation_heading_path_needs_the_path_and_the_plan_values() -> None:
    with pytest.raises(ValueError, match="speed_prior"):
        FollowerConfig(formation_heading="path")
    cfg = FollowerConfig(formation_heading="path", speed_prior=0.5)
    with pytest.raises(ValueError, match="centre path"):
        Follower(cfg)
    assert Follower(cfg, path=east_then_turn()).progress is not None


def test_formation_heading_path_follows_the_plan_through_a_turn_without_replies() -> None:
    """Synced by one reply heading east at t ~ 0.4 s; from then psi_f_hat is the path's at
    s = v_f t: east on the leg, turning clockwise at v_f / R after s = 100 m (t = 200 s),
    with no reply at all in between; the heading filter would keep heading east."""
    f = Follower(FollowerConfig(formation_heading="path", speed_prior=0.5),
                 path=east_then_turn())
    sh = Shell(f, surge=0.5)
    sh.run_until(0.0)
    sh.answer(sh.pings[0], D, EAST)
    sh.run_until(1.0)
    assert f.progress is not None and f.progress.synced
    assert f._psi_f_and_rate(150.0) == pytest.approx((0.5 * math.pi, 0.0))
    psi, omega = f._psi_f_and_rate(220.0)  # 10 m into the turn: 0.5 rad further
    assert psi == pytest.approx(0.5 * math.pi + 10.0 / 20.0)
    assert omega == pytest.approx(0.5 / 20.0)
    assert f.heading_filter.estimate(220.0)[0] == pytest.approx(EAST, abs=1e-9)


def test_formation_heading_path_falls_back_to_the_filter_when_headings_do_not_match() -> None:
    """Replies heading north on an eastbound leg match nowhere: after max_mismatches (3)
    the formation heading is the heading filter's again."""
    f = Follower(FollowerConfig(formation_heading="path", speed_prior=0.5),
                 path=east_then_turn())
    sh = Shell(f)
    for k in range(4):
        sh.run_until(2.0 * SLOT * k)
        sh.answer(sh.pings[-1], D, 0.0)
    sh.run_until(4.0 * SLOT * 2)
    assert f.progress is not None and not f.progress.synced
    assert f._psi_f_and_rate(17.0)[0] == pytest.approx(f.heading_filter.estimate(17.0)[0])


# --- current feed-forward ------------------------------------------------------------------------


def test_current_feedforward_needs_the_joint_estimator() -> None:
    with pytest.raises(ValueError, match="current_feedforward"):
        FollowerConfig(current_feedforward=True)


def test_current_feedforward_crabs_against_the_bias_turned_to_ned_and_low_passed() -> None:
    """A bias of 0.1 m/s to starboard of a formation heading north is a current toward
    east: the crab is -asin(0.1 / v_f). The current is kept in NED: heading east, the same
    current runs along the formation and asks for no crab; a new bias reaches the
    low-passed current with the time constant."""
    sh = Shell.of(estimator="joint", speed_prior=0.5, current_feedforward=True,
                  current_time_constant=100.0, robust_start={"enabled": False})
    f = sh.follower
    sh.run_until(0.0)
    sh.answer(sh.pings[0], D, 0.0)
    sh.run_until(1.0)
    joint = f.estimate.joint
    assert joint is not None and joint.ready
    head = joint._hist[-1]
    head.x[2:, 0] = (0.0, 0.1)  # b: 0.1 m/s to starboard
    t = head.t
    f.current_ned = None  # the ticks so far low-passed a zero bias: start afresh
    assert f._crab(0.1, t, 0.0) == pytest.approx(-math.asin(0.1 / 0.5))
    assert f.current_ned == pytest.approx((0.0, 0.1))
    assert f._crab(0.0, t, 0.5 * math.pi) == pytest.approx(0.0, abs=1e-12)
    head.x[2:, 0] = (0.0, 0.0)  # the bias now says no current: 1 s of 100 s
    f._crab(1.0, t, 0.0)
    assert f.current_ned == pytest.approx((0.0, 0.1 * (1.0 - 0.01)))


# --- modes (medusa_onboard/roles/modes.py) in the core -------------------------------------------


def ranging_with(sh: Shell, t_end: float, r: dict[int, float]) -> None:
    """Tick up to ``t_end`` [s], answering every new ping to a leader in ``r`` with the range
    ``r[leader]`` [m] (the others go unanswered). A ping at ``t`` is answered on the tick
    ``t + 0.8`` s (0.4 s turnaround, r / 750 s, 0.3 s delay)."""
    while sh.k / 10.0 <= t_end + 1e-9:
        n = len(sh.pings)
        sh.run_until(sh.k / 10.0)
        for p in sh.pings[n:]:
            if p.msg.target in r:
                sh.answer(p, r[p.msg.target])


def transitions(sh: Shell) -> list[tuple[float, str | None, str]]:
    return [(tr.t, tr.old and tr.old.value, tr.new.value)
            for tr in sh.follower.drain_transitions()]


def test_modes_waiting_acquiring_in_formation_from_real_frames() -> None:
    """The initial mode on the first tick; acquiring on leader 2's first range (0.8 s); the
    errors are known (and zero) once leader 3's range is in (2.8 s): in formation 20 s
    later. Thrusters off while waiting, and while leader 3 is not heard yet."""
    sh = Shell.of()
    ranging_with(sh, 30.0, {2: D, 3: D})
    assert transitions(sh) == [(0.0, None, "waiting"), (0.8, "waiting", "acquiring"),
                               (22.8, "acquiring", "in_formation")]
    assert all(sh.outputs[k / 10].cmd_port == sh.outputs[k / 10].cmd_stbd == 0.0
               for k in range(28))
    assert sh.follower.drain_transitions() == []  # drained


def test_modes_waiting_for_ever_without_replies_thrusters_off() -> None:
    sh = Shell.of()
    sh.run_until(200.0)
    assert transitions(sh) == [(0.0, None, "waiting")]
    assert all(o.cmd_port == o.cmd_stbd == 0.0 for o in sh.outputs.values())


def degraded_shell(**cfg: object) -> Shell:
    """Leaders at 14 m and 16 m (eps = 2, delta = 2, within 3 m: in formation at 22.8 s)
    until 8 s, then leader 2 only: leader 3's last range came on the 6.8 s tick, so
    degraded on the 36.9 s tick."""
    sh = Shell.of(**cfg)
    ranging_with(sh, 8.0, {2: 14.0, 3: 16.0})
    ranging_with(sh, 36.8, {2: 14.0})
    assert sh.follower.estimate.range_filters[3].t_last == 6.8
    assert sh.follower.modes.mode.value == "in_formation"
    return sh


def test_degraded_caps_the_laws_speed_reference_at_a_share_of_the_planned_speed() -> None:
    sh = degraded_shell(speed_prior=0.4, modes={"degraded_speed_factor": 1.1})
    f = sh.follower
    assert sh.est(36.8)["v_ref"] == f.formation.v_ref  # not yet
    ranging_with(sh, 40.0, {2: 14.0})
    (tr,) = f.drain_transitions()[-1:]
    assert (tr.t, tr.new.value) == (36.9, "degraded")
    assert tr.reason == "no range from leader 3 for 30.1 s"
    e = sh.est(40.0)
    assert f.formation.v_ref == pytest.approx(KSP * 2.0 + f.formation.xi, abs=1e-3)
    assert f.formation.v_ref > 0.5  # the law wants more than the cap
    assert e["v_ref"] == pytest.approx(1.1 * 0.4, abs=1e-12)
    assert e["psi_ref"] == f.formation.psi_ref == pytest.approx(EAST + math.pi / 4, abs=1e-6)
    out = sh.outputs[40.0]
    assert out.cmd_port + out.cmd_stbd > 0.0


def test_lost_stops_the_thrusters_and_the_law_resumes_with_its_integrator_frozen() -> None:
    """Both leaders silent after 8 s (leader 2's last range on the 8.8 s tick): degraded at
    36.9 s, lost at 68.9 s, thrusters off, xi frozen; leader 2's reply to the 100 s ping
    recovers and the law integrates from its last value, not over the silence."""
    sh = Shell.of()
    ranging_with(sh, 8.0, {2: 14.0, 3: 16.0})
    ranging_with(sh, 69.0, {})
    assert [(t, new) for t, _, new in transitions(sh)][-2:] == [(36.9, "degraded"),
                                                             (68.9, "lost")]
    xi = sh.est(68.9)["xi"]
    ranging_with(sh, 99.9, {})
    # lost: thrusters off (the vehicle, at rest here, has not moved modes.lost_travel_max
    # since its last range: tests/test_formation_safety.py has the brake beyond it)
    assert all(sh.outputs[k / 10].cmd_port == sh.outputs[k / 10].cmd_stbd == 0.0
               for k in range(689, 1000))
    assert sh.est(99.9)["v_ref"] == 0.0 and math.isnan(sh.est(99.9)["psi_ref"])
    assert sh.est(99.9)["xi"] == xi
    ranging_with(sh, 100.8, {2: 14.0, 3: 16.0})
    (tr,) = sh.follower.drain_transitions()
    assert (tr.t, tr.new.value) == (100.8, "recovering")
    assert tr.reason == "range from leader 2 again (0.0 s old)"
    e = sh.est(100.8)
    assert e["xi"] == pytest.approx(xi + KI * e["eps_hat"] * 0.1, rel=1e-9)  # one tick
    ranging_with(sh, 103.0, {2: 14.0, 3: 16.0})
    assert e["v_ref"] > 0.0 and sh.outputs[103.0].cmd_port + sh.outputs[103.0].cmd_stbd > 0.0


def test_lost_hold_heading_keeps_the_last_formation_heading_at_lost_speed() -> None:
    sh = Shell.of(modes={"lost_action": "hold_heading", "lost_speed": 0.3})
    ranging_with(sh, 8.0, {2: 14.0, 3: 16.0})
    ranging_with(sh, 80.0, {})
    assert sh.follower.modes.mode.value == "lost"
    e = sh.est(80.0)
    assert e["v_ref"] == 0.3 and e["psi_ref"] == pytest.approx(EAST, abs=1e-12)
    out = sh.outputs[80.0]
    assert out.cmd_port + out.cmd_stbd > 0.0  # thrust ahead towards 0.3 m/s from rest


def test_abort_command_stops_for_good() -> None:
    sh = Shell.of()
    ranging_with(sh, 30.0, {2: D, 3: D})
    sh.follower.abort(30.05, "operator abort")
    ranging_with(sh, 60.0, {2: D, 3: D})
    assert transitions(sh)[-1] == (30.05, "in_formation", "abort")
    assert all(sh.outputs[k / 10].cmd_port == sh.outputs[k / 10].cmd_stbd == 0.0
               for k in range(301, 601))
    assert len(sh.pings) == 31  # ranging goes on


def test_joint_estimator_sigma_feeds_the_lost_check() -> None:
    """lost_sigma below the joint prior's 5 m: lost on the tick after acquiring."""
    sh = Shell.of(estimator="joint", speed_prior=0.5, modes={"lost_sigma": 1.0},
                  robust_start={"enabled": False})  # the goal prior at the first range
    ranging_with(sh, 2.0, {2: D, 3: D})
    got = sh.follower.drain_transitions()
    assert [tr.new.value for tr in got] == ["waiting", "acquiring", "lost"]
    assert got[2].t == pytest.approx(got[1].t + 0.1)
    assert got[2].reason.startswith("position sigma ") and got[2].reason.endswith(
        " m above 1.0 m")


def test_abort_before_the_first_tick_follows_the_initial_mode() -> None:
    sh = Shell.of()
    sh.follower.abort(0.0, "operator abort")
    sh.run_until(10.0)
    assert transitions(sh) == [(0.0, None, "waiting"), (0.0, "waiting", "abort")]
    assert all(o.cmd_port == o.cmd_stbd == 0.0 for o in sh.outputs.values())
