"""Event-triggered coordination of the two leaders on the centre-path parameter."""

from __future__ import annotations

import math
import random

import pytest

from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.guidance.coordination import CoordinationGains, Coordinator
from medusa_onboard.guidance.path_following import PathFollower, PathFollowingGains
from medusa_onboard.guidance.paths import Line, lawnmower
from medusa_onboard.guidance.paths import Path as PathOf
from medusa_onboard.roles.core_io import NavSample, RadioMessage
from medusa_onboard.roles.leader import Leader as LeaderCore
from medusa_onboard.roles.leader import LeaderCoreConfig

D = 13.0
V_D = 0.5
DT = 0.1  # 10 Hz, as DSOR


# --- the law -------------------------------------------------------------------------------


def test_no_correction_before_a_neighbour_is_heard_and_first_step_broadcasts() -> None:
    c = Coordinator(2, [3], CoordinationGains(), V_D)
    assert c.step(0.0, 7.0) == (0.0, True)
    assert c.broadcasts == 1
    assert c.step(0.1, 7.05) == (0.0, False)


def test_correction_uses_predicted_neighbour_mean() -> None:
    c = Coordinator(2, [3, 4], CoordinationGains(k=0.8), V_D)
    c.on_broadcast(0.0, 3, 10.0)
    v_c, _ = c.step(2.0, 12.0)  # neighbour predicted at 10 + 0.5 * 2 = 11
    assert v_c == pytest.approx(-0.8 * math.tanh(1.0))
    assert c.predicted(2.0, 3) == pytest.approx(11.0)
    c.on_broadcast(2.0, 4, 14.0)
    v_c, _ = c.step(4.0, 13.0)  # mean of 12 and 15 = 13.5
    assert v_c == pytest.approx(-0.8 * math.tanh(-0.5))
    assert c.last_error == pytest.approx(-0.5)


def test_ignores_strangers_itself_and_stale_messages() -> None:
    with pytest.raises(ValueError):
        Coordinator(2, [2, 3], CoordinationGains(), V_D)
    c = Coordinator(2, [3], CoordinationGains(), V_D)
    c.on_broadcast(0.0, 9, 100.0)
    c.on_broadcast(0.0, 2, 100.0)
    assert c.step(5.0, 0.0)[0] == 0.0
    c.on_broadcast(5.0, 3, 2.5)
    c.on_broadcast(4.0, 3, 50.0)  # older than what is held
    assert c.predicted(5.0, 3) == pytest.approx(2.5)


# --- which message is held: reordering and restarts, transition by transition -------------


def test_message_transitions_reorder_window_and_restart() -> None:
    """Per neighbour: nothing held -> the first message; newer or equal stamp -> replaces;
    older by <= reorder_window (2 s) -> dropped; older by more -> a restart, taken."""
    c = Coordinator(2, [3], CoordinationGains(reorder_window=2.0), V_D)
    assert c.predicted(100.0, 3) is None  # nothing held
    c.on_broadcast(100.0, 3, 50.0)  # first: taken
    assert c.predicted(100.0, 3) == pytest.approx(50.0)
    c.on_broadcast(101.0, 3, 50.6)  # newer: replaces
    assert c.predicted(101.0, 3) == pytest.approx(50.6)
    c.on_broadcast(101.0, 3, 50.7)  # same stamp (a repeat): replaces
    assert c.predicted(101.0, 3) == pytest.approx(50.7)
    c.on_broadcast(100.5, 3, 99.0)  # 0.5 s older: a reordered datagram, dropped
    c.on_broadcast(99.0, 3, 99.0)  # exactly the window older: still dropped
    assert c.predicted(101.0, 3) == pytest.approx(50.7)
    assert (c.dropped, c.restarts) == (2, 0)
    c.on_broadcast(98.9, 3, 3.0)  # 2.1 s older: the neighbour's clock went back, taken
    assert (c.dropped, c.restarts) == (2, 1)
    assert c.predicted(101.0, 3) == pytest.approx(3.0 + V_D * 2.1)
    c.on_broadcast(99.5, 3, 3.4)  # after the restart: newer than the new epoch, taken
    assert c.predicted(99.5, 3) == pytest.approx(3.4)
    c.on_broadcast(99.2, 3, 7.0)  # within the window of the new epoch: dropped
    assert c.predicted(99.5, 3) == pytest.approx(3.4)
    assert (c.dropped, c.restarts) == (3, 1)


def test_a_neighbour_restarted_on_its_own_clock_is_taken_back_at_once() -> None:
    """A leader whose stamps restart near 0 (a daemon clock since start) after 600 s: its
    first new message is used, not ignored for the rest of the mission."""
    c = Coordinator(2, [3], CoordinationGains(), V_D)
    c.on_broadcast(600.0, 3, 300.0)
    c.on_broadcast(0.5, 3, 295.0)  # restarted: 599.5 s back, 5 m behind where it was
    assert c.restarts == 1 and c.dropped == 0
    assert c.predicted(0.5, 3) == pytest.approx(295.0)
    c.on_broadcast(1.5, 3, 295.6)  # and it goes on from there
    assert c.predicted(1.5, 3) == pytest.approx(295.6)


def test_each_neighbour_has_its_own_held_message() -> None:
    c = Coordinator(2, [3, 4], CoordinationGains(), V_D)
    c.on_broadcast(50.0, 3, 10.0)
    c.on_broadcast(10.0, 4, 20.0)  # much older than 3's, but 4's first: taken
    c.on_broadcast(49.0, 3, 0.0)  # 3's reordered one: dropped
    assert c.predicted(50.0, 3) == pytest.approx(10.0)
    assert c.predicted(10.0, 4) == pytest.approx(20.0)
    assert (c.dropped, c.restarts) == (1, 0)


def test_reorder_window_zero_takes_every_older_message_as_a_restart() -> None:
    c = Coordinator(2, [3], CoordinationGains(reorder_window=0.0), V_D)
    c.on_broadcast(10.0, 3, 5.0)
    c.on_broadcast(9.99, 3, 4.0)
    assert c.restarts == 1 and c.predicted(9.99, 3) == pytest.approx(4.0)


def test_threshold_constant_part() -> None:
    g = CoordinationGains(c0=0.1, c1=0.0, refresh_period=math.inf)
    c = Coordinator(3, [2], g, V_D)
    assert c.step(100.0, 0.0)[1]  # first step
    assert not c.step(101.0, 0.5 + 0.09)[1]  # prediction 0.5, error 0.09 < 0.1
    assert c.step(101.5, 0.75 + 0.11)[1]  # error 0.11 > 0.1: broadcast
    assert not c.step(102.5, 1.36 + 0.05)[1]  # measured from the new broadcast (0.86 + 0.5)
    assert c.broadcasts == 2


def test_threshold_decays_from_the_first_step() -> None:
    g = CoordinationGains(c0=0.001, c1=5.0, alpha=1.0, refresh_period=math.inf)
    c = Coordinator(3, [2], g, V_D)
    c.step(1000.0, 0.0)  # mission clock starts at 1000 s: threshold counts from here
    thr = 0.001 + 5.0 * math.exp(-1.0)
    assert c.threshold(1001.0) == pytest.approx(thr)
    assert not c.step(1001.0, 0.5 + thr - 0.01)[1]
    assert c.step(1001.0, 0.5 + thr + 0.01)[1]
    assert c.threshold(1020.0) == pytest.approx(0.001, abs=1e-7)


def test_refresh_period_repeats_an_unchanged_value() -> None:
    c = Coordinator(3, [2], CoordinationGains(refresh_period=10.0), V_D)
    sends = [c.step(0.1 * n, V_D * 0.1 * n)[1] for n in range(301)]  # exactly on prediction
    assert [round(0.1 * n, 1) for n, s in enumerate(sends) if s] == [0.0, 10.0, 20.0, 30.0]


# --- two coordinators, kinematic gamma' = v_d + v_c -----------------------------------------


def coordinate(loss: float, seed: int = 1, duration: float = 200.0) -> dict:
    rng = random.Random(seed)
    co = {i: Coordinator(i, [5 - i], CoordinationGains(), V_D) for i in (2, 3)}
    gamma = {2: 5.0, 3: 0.0}  # leader 2 starts 5 m ahead
    late = {2: 0, 3: 0}
    err = []
    for n in range(int(duration / DT)):
        t = n * DT
        v = {}
        for i in (2, 3):
            v[i], send = co[i].step(t, gamma[i])
            if send:
                late[i] += t >= 50.0
                if rng.random() >= loss:
                    co[5 - i].on_broadcast(t, i, gamma[i])
        for i in (2, 3):
            gamma[i] += (V_D + v[i]) * DT
        err.append((t, gamma[2] - gamma[3]))
    return {"err": err, "late": late, "total": {i: co[i].broadcasts for i in co}}


@pytest.mark.parametrize("loss", [0.0, 0.3, 0.6])
def test_two_coordinators_converge(loss: float) -> None:
    r = coordinate(loss)
    err = r["err"]
    assert err[0][1] > 4.5
    assert max(abs(e) for t, e in err if t >= 20.0) < 0.01
    assert abs(err[-1][1]) < 0.005
    # once converged, only the periodic refresh is left: far below 10 Hz (<= 0.1 Hz each)
    for i in (2, 3):
        assert r["late"][i] <= 150.0 / 10.0 + 1
    assert sum(r["total"].values()) < 0.05 * 2 * 200.0 / DT


def started_apart(stamp_offset3: float, start3: float = 20.0,
                  duration: float = 160.0) -> list[tuple[float, float]]:
    """(t, gamma_2 - gamma_3) of two kinematic leaders (gamma' = v_d + v_c) from gamma = 0,
    leader 3 held still until ``start3`` [s]; leader 3 stamps its messages and makes its
    predictions ``stamp_offset3`` s behind leader 2's clock (0: a common clock)."""
    co = {i: Coordinator(i, [5 - i], CoordinationGains(k=0.2, c0=0.25), V_D) for i in (2, 3)}
    offset = {2: 0.0, 3: stamp_offset3}
    gamma = {2: 0.0, 3: 0.0}
    out = []
    for n in range(int(duration / DT)):
        t = n * DT
        v = {2: 0.0, 3: -V_D}  # leader 3 not running yet
        for i in (2, 3) if t >= start3 else (2,):
            ti = t - offset[i]
            v[i], send = co[i].step(ti, gamma[i])
            if send:
                co[5 - i].on_broadcast(ti, i, gamma[i])
        for i in (2, 3):
            gamma[i] += (V_D + v[i]) * DT
        out.append((t, gamma[2] - gamma[3]))
    return out


def test_leaders_started_20_s_apart_converge_on_a_common_clock_only() -> None:
    """The issue: stamps on each daemon's clock since start put leaders started 20 s apart
    v_d * 20 s = 10 m apart for good; on a common clock they close the gap (at 2 k = 0.4
    m/s while saturated) and stay within the event threshold c0 = 0.25 m."""
    common = started_apart(0.0)
    apart = started_apart(20.0)
    assert common[199][1] == pytest.approx(V_D * 20.0, abs=0.1)  # the gap when 3 starts
    assert max(abs(e) for t, e in common if t >= 60.0) < 0.3
    assert min(e for t, e in apart if t >= 60.0) == pytest.approx(10.0, abs=0.3)


# --- the leader core hands the coordinator the common clock --------------------------------


def leader_core() -> LeaderCore:
    """Leader 2's core (port, -d/2) on a centre path heading north from the origin."""
    centre = PathOf([Line((0.0, 0.0), (500.0, 0.0))])
    return LeaderCore(LeaderCoreConfig(), 2, centre, -D / 2, V_D, neighbours=(3,))


def nav_at(t: float, x: float, offset: float | None) -> NavSample:
    """Leader 2 on its path at ``x`` [m north], heading north at v_d, vehicle time ``t``."""
    return NavSample(t=t, heading=0.0, yaw_rate=0.0, surge=V_D, x=x, y=-D / 2,
                     common_offset=offset)


UTC0 = 1.8e9  # s since the Unix epoch (2027): the common clock of a hardware leader


def test_leader_stamps_and_predicts_on_the_common_clock() -> None:
    leader = leader_core()
    offset = UTC0 - 5.0  # vehicle clock 5 s after the daemon's start = UTC0
    leader.on_sensors(nav_at(5.0, 10.0, offset))
    leader.tick(4.9)
    leader.on_sensors(nav_at(5.0, 10.0, offset))
    out = leader.tick(5.0)
    (msg,) = out.radio  # the first coordinated tick broadcasts
    assert msg.t == UTC0 and msg.src == 2 and msg.gamma == pytest.approx(10.0)
    # leader 3 said 12 m at UTC0 - 2 s: predicted 13 m now, so leader 2 speeds up
    leader.on_radio(RadioMessage(src=3, gamma=12.0, t=UTC0 - 2.0))
    leader.on_sensors(nav_at(5.1, 10.05, offset))
    leader.tick(5.1)
    assert leader.coordinator.last_error == pytest.approx(10.05 - (12.0 + V_D * 2.1))
    assert leader.v_c == pytest.approx(-0.1 * math.tanh(leader.coordinator.last_error))


def test_leader_without_common_time_follows_at_v_d_sends_nothing_and_waits() -> None:
    """No GNSS time yet (common_offset None): no broadcast, a neighbour's message is kept but
    not used (v_c = 0: the path at v_d); with the first offset, it coordinates at once."""
    leader = leader_core()
    leader.on_radio(RadioMessage(src=3, gamma=40.0, t=UTC0))  # far ahead
    for n in range(30):
        leader.on_sensors(nav_at(0.1 * n, 0.05 * n, None))
        out = leader.tick(0.1 * n)
        assert out.radio == [] and leader.v_c == 0.0
    assert leader.coordinator.broadcasts == 0
    assert out.cmd_port > 0.0 and out.cmd_stbd > 0.0  # following its path meanwhile
    leader.on_sensors(nav_at(3.0, 1.5, UTC0 - 3.0))
    out = leader.tick(3.0)
    assert [m.t for m in out.radio] == [UTC0]
    assert leader.v_c == pytest.approx(0.1 * math.tanh(40.0 - 1.5), rel=1e-9)  # catches up


# --- two leaders on the offset lawnmower paths ---------------------------------------------


class Leader:
    """Unicycle leader: heading and speed follow their references with 1 s time constants,
    yaw rate limited to u / R_min (R_min = 5 m)."""

    def __init__(self, sid: int, lateral: float, gamma0: float) -> None:
        centre = lawnmower((120.0, 120.0), -math.pi / 2, 120.0, 60.0, 3, "left")
        self.path = centre.offset(lateral)
        s0 = self.path.from_base(gamma0)
        self.x, self.y = self.path.point(s0)
        self.psi = self.path.heading(s0)
        self.u = V_D
        self.pf = PathFollower(self.path, PathFollowingGains())
        self.co = Coordinator(sid, [5 - sid], CoordinationGains(), V_D)
        self.u_ref = V_D
        self.psi_ref = self.psi
        self.done = False
        self.kappa = 0.0

    def control(self, t: float, peer: Leader, rng: random.Random, loss: float) -> None:
        out = self.pf.step(t, self.x, self.y, self.psi, self.u)
        v_c, send = self.co.step(t, out.gamma_base)
        if send and rng.random() >= loss:
            peer.co.on_broadcast(t, self.co.own_id, out.gamma_base)
        # surge reference on the offset path, clamped to the DSOR surge limit 0.7 m/s
        self.u_ref = 0.0 if out.done else min(0.7, max(0.0, (V_D + v_c) * out.speed_scale))
        self.psi_ref = out.psi_ref
        self.done = out.done
        self.kappa = self.path.base.curvature(out.gamma_base) if self.path.base else 0.0

    def advance(self, dt: float) -> None:
        self.u += (self.u_ref - self.u) * (1.0 - math.exp(-dt))
        r = max(-0.1, min(0.1, wrap_pi(self.psi_ref - self.psi)))
        self.psi = wrap_pi(self.psi + r * dt)
        self.x += self.u * math.cos(self.psi) * dt
        self.y += self.u * math.sin(self.psi) * dt


def formation(loss: float, seed: int = 3) -> list[tuple[float, float, float, float, bool]]:
    """(t, distance, worst perpendicularity error [deg], centre curvature, both done)."""
    rng = random.Random(seed)
    a, b = Leader(2, -D / 2, 5.0), Leader(3, D / 2, 0.0)  # port leader starts 5 m ahead
    log = []
    dt = 0.05
    n = 0
    while n * dt < 1300.0:
        t = n * dt
        if n % 2 == 0:
            a.control(t, b, rng, loss)
            b.control(t, a, rng, loss)
            seg = math.atan2(b.y - a.y, b.x - a.x)
            perp = max(abs(math.degrees(wrap_pi(seg - v.psi - math.pi / 2))) for v in (a, b))
            dist = math.hypot(b.x - a.x, b.y - a.y)
            log.append((t, dist, perp, a.kappa, a.done and b.done))
            if a.done and b.done:
                break
        a.advance(dt)
        b.advance(dt)
        n += 1
    return log


@pytest.mark.parametrize("loss", [0.0, 0.3])
def test_leaders_stay_abreast_at_distance_d(loss: float) -> None:
    log = formation(loss)
    assert log[-1][4], "leaders did not finish the path"
    assert log[-1][0] == pytest.approx(548.5 / V_D, rel=0.02)
    assert log[0][1] > D + 0.5  # starts out of formation (5 m apart along the path)
    settled = [r for r in log if r[0] >= 30.0]
    turns = [r for r in settled if r[3] != 0.0]
    assert turns
    # measured (loss 0 / 0.3): |dist - d| <= 0.015 m, perpendicularity <= 1.0 deg, worst
    # at the start and end of each half circle, where the speed references step
    assert max(abs(r[1] - D) for r in settled) < 0.05
    assert max(r[2] for r in settled) < 2.0
    assert max(r[2] for r in turns) < 2.0


# --- forged and wrong-clock stamps (issue 10) ----------------------------------------------


def kinematic_pair(inject: dict[float, tuple[float, float]] | None = None,
                   clock3: float = 0.0, duration: float = 200.0,
                   gains: CoordinationGains | None = None) -> tuple[list, dict]:
    """(t, gamma_2 - gamma_3) of two kinematic leaders on the shipped gains (k = 0.1 m/s,
    c0 = 0.25 m), from 5 m apart, and their coordinators. ``inject``: at mission time t,
    leader 2 receives one extra message (stamp, gamma) claiming to be leader 3's (a forged
    frame that got through). ``clock3``: leader 3's common clock is this far ahead [s]."""
    gains = gains or LeaderCoreConfig().coordination
    co = {i: Coordinator(i, [5 - i], gains, V_D) for i in (2, 3)}
    gamma = {2: 5.0, 3: 0.0}
    offset = {2: 0.0, 3: clock3}
    pending = dict(inject or {})
    out = []
    for n in range(int(duration / DT)):
        t = n * DT
        for t_inj in [k for k in pending if k <= t]:
            stamp, g = pending.pop(t_inj)
            co[2].on_broadcast(stamp, 3, g)
        v = {}
        for i in (2, 3):
            ti = t + offset[i]
            v[i], send = co[i].step(ti, gamma[i])
            if send:
                co[5 - i].on_broadcast(ti, i, gamma[i])
        for i in (2, 3):
            gamma[i] += (V_D + v[i]) * DT
        out.append((t, gamma[2] - gamma[3]))
    return out, co


FAR = 2**64 / 1e6 - 1.0  # the largest MEDUSA_COORDINATION.time_usec [s]
UNBOUNDED = LeaderCoreConfig().coordination.model_copy(
    update={"future_window": math.inf, "max_age": math.inf})  # the code before issue 10


def test_one_forged_far_future_stamp_is_refused_and_counted() -> None:
    """Issue 10: one forged coordination frame stamped far in the future (here at 100 s,
    once converged). Before the bound, leader 2 held it as leader 3's message: its
    prediction gamma + v_d (t - t_j) was minus 10^13 m, v_c saturated at -k until leader 3's
    next message (up to refresh_period = 10 s once converged, event triggering sends
    nothing else), which the restart rule then took: the gap swung by ~1 m. Now the stamp
    is more than future_window ahead of leader 2's own time: refused, counted, nothing
    moves."""
    clean, _ = kinematic_pair()
    before, co = kinematic_pair(inject={100.0: (FAR, 0.0)}, gains=UNBOUNDED)
    assert co[2].restarts == 1  # the next genuine message taken as a "restart"
    assert max(abs(e) for t, e in before if t >= 100.0) > 0.5  # measured: 0.64 m
    assert abs(before[-1][1]) < 0.3  # then recovered: not "for the rest of the mission"
    forged, co = kinematic_pair(inject={100.0: (FAR, 0.0)})
    assert co[2].future == 1 and co[2].restarts == 0
    after = [abs(e) for t, e in forged if t >= 60.0]
    assert max(after) < 0.3  # within the event threshold c0 = 0.25 m (+ a step)
    assert [e for _, e in forged] == [e for _, e in clean]


def test_a_forged_stamp_just_inside_the_window_does_little() -> None:
    """A stamp 0.9 s ahead (inside future_window = 1 s) with a gamma 50 m off: held until
    leader 3's next message replaces it; the gap stays within 1 m."""
    forged, co = kinematic_pair(inject={100.0: (100.9, 50.0)})
    assert co[2].future == 0
    assert max(abs(e) for t, e in forged if t >= 60.0) < 1.0


def test_a_neighbour_whose_clock_is_an_hour_ahead_does_not_drive_the_leaders_apart() -> None:
    """A signed but wrong clock: leader 3's common time an hour ahead. Before the bounds
    leader 2 predicted leader 3 1800 m behind and leader 3 predicted leader 2 1800 m ahead,
    for good: both saturated, the gap grew at 2 k = 0.2 m/s for the rest of the mission.
    Now each refuses the other's stamps (counted: future, stale): no coordination, but the
    gap stays where it was (5 m, each at v_d)."""
    before, _ = kinematic_pair(clock3=3600.0, gains=UNBOUNDED)
    assert before[-1][1] == pytest.approx(5.0 - 2 * 0.1 * 200.0, abs=0.5)  # -35 m
    out, co = kinematic_pair(clock3=3600.0)
    assert co[2].future > 0 and co[3].stale > 0
    assert all(e == pytest.approx(5.0) for _, e in out)


def test_a_message_received_before_the_first_step_is_checked_at_it() -> None:
    """A leader without common time yet holds what it hears; its first step refuses what is
    too far ahead of (or behind) that time."""
    g = CoordinationGains(k=0.1, c0=0.25)
    c = Coordinator(2, [3], g, V_D)
    c.on_broadcast(FAR, 3, 0.0)
    assert c.step(100.0, 50.0)[0] == 0.0 and c.future == 1
    c2 = Coordinator(2, [3], g, V_D)
    c2.on_broadcast(10.0, 3, 0.0)
    assert c2.step(100.0, 50.0)[0] == 0.0 and c2.stale == 1
    c3 = Coordinator(2, [3], g, V_D)
    c3.on_broadcast(99.5, 3, 50.0)
    c3.step(100.0, 50.0)
    assert (c3.future, c3.stale) == (0, 0) and c3.predicted(100.0, 3) == pytest.approx(50.25)


def test_the_bounds_are_config_keys() -> None:
    g = CoordinationGains(future_window=5.0, max_age=60.0)
    c = Coordinator(2, [3], g, V_D)
    c.step(100.0, 0.0)
    c.on_broadcast(104.0, 3, 0.0)
    c.on_broadcast(41.0, 3, 0.0)
    assert (c.future, c.stale, c.restarts) == (0, 0, 1)
    c.on_broadcast(106.0, 3, 0.0)
    c.on_broadcast(39.0, 3, 0.0)
    assert (c.future, c.stale) == (1, 1)
    with pytest.raises(ValueError):
        CoordinationGains(future_window=-1.0)
