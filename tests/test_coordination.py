"""Event-triggered coordination of the two leaders on the centre-path parameter."""

from __future__ import annotations

import math
import random

import pytest

from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.guidance.coordination import CoordinationGains, Coordinator
from medusa_onboard.guidance.path_following import PathFollower, PathFollowingGains
from medusa_onboard.guidance.paths import lawnmower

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
    assert c.step(0.0, 0.0)[0] == 0.0
    c.on_broadcast(5.0, 3, 2.5)
    c.on_broadcast(4.0, 3, 50.0)  # older than what is held
    assert c.predicted(5.0, 3) == pytest.approx(2.5)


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
