"""The joint range-only estimator (medusa_onboard/estimation/joint.py) against hand-computed
steps and small synthetic scenarios.

Formation frame: origin at the leaders' midpoint, x along the formation heading psi_f, y to
starboard [m]; leader 2 (port) at p2 = (0, -d/2), leader 3 (starboard) at p3 = (0, +d/2);
the goal is (-sqrt(3)/2 d, 0). Headings in rad (NED, clockwise from north), times in s.

The synthetic scenarios move a true follower with the process model itself (straight
formation, omega = 0, a constant water current as the true bias) and feed the filter
exact or noisy ranges dated at their exchange midpoint, delivered 0.6 s later as in a run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from medusa_onboard.estimation.joint import (
    JointConfig,
    JointInputs,
    JointRangeFilter,
    process_noise,
    range_and_jacobian,
    transition,
)

D = 13.0
L = math.sqrt(3.0) / 2.0 * D
VF = 0.5  # planned formation speed [m/s]
P2, P3 = (0.0, -D / 2), (0.0, D / 2)
ANCHOR = {2: P2, 3: P3}
STILL = JointInputs(surge=VF, heading=0.0, psi_f=0.0, omega=0.0)  # keeping station


def make(**cfg: object) -> JointRangeFilter:
    return JointRangeFilter(JointConfig(**cfg), D, VF)


def true_range(q: tuple[float, float], leader: int) -> float:
    p = ANCHOR[leader]
    return math.hypot(q[0] - p[0], q[1] - p[1])


# --- process model ---------------------------------------------------------------------------


def test_one_predict_step_by_hand() -> None:
    """qx' = u cos(psi - psi_f) - v_f + omega qy + bx, qy' = u sin(psi - psi_f) - omega qx + by,
    b' = omega (by, -bx): one 0.1 s step from a given state with u = 0.55 m/s, psi - psi_f =
    0.1 rad, omega = 0.02 rad/s. Exact ZOH values by hand (rotation E, its integral W; b
    turns with E, its integral is dt E b) and, to O(dt^2), the Euler step of the equations;
    P' = F P F' + Q."""
    f = make()
    inp = JointInputs(surge=0.55, heading=1.1, psi_f=1.0, omega=0.02)
    f.start(0.0, inp)
    x0 = f.state(0.0)
    np.testing.assert_allclose(x0, [-L, 0.0, 0.0, 0.0])  # the prior: the goal, no bias
    f.step(0.1, inp)
    dt, w = 0.1, 0.02
    gx, gy = 0.55 * math.cos(0.1) - VF, 0.55 * math.sin(0.1)
    a = w * dt
    e = np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])
    wi = np.array([[math.sin(a), 1 - math.cos(a)], [-(1 - math.cos(a)), math.sin(a)]]) / w
    q1 = e @ np.array([-L, 0.0]) + wi @ np.array([gx, gy])
    x1 = f.state(0.1)
    np.testing.assert_allclose(x1[:2], q1, atol=1e-12)
    euler = (-L + dt * (gx + w * 0.0), 0.0 + dt * (gy - w * (-L)))
    np.testing.assert_allclose(x1[:2], euler, atol=2e-4)
    # the covariance: prior diag(25, 25, 0.01, 0.01) through F, plus Q
    F, G = transition(inp, VF, dt)
    np.testing.assert_allclose(F[:2, :2], e, atol=1e-15)
    np.testing.assert_allclose(F[:2, 2:], dt * e, atol=1e-15)
    np.testing.assert_allclose(F[2:, 2:], e, atol=1e-15)
    np.testing.assert_array_equal(F[2:, :2], 0.0)
    # a bias of 0.1 m/s to starboard, by the equations (Euler) over the step
    b0 = np.array([0.0, 0.1])
    np.testing.assert_allclose(F[2:, 2:] @ b0, b0 + dt * w * np.array([b0[1], -b0[0]]),
                               atol=1e-6)
    np.testing.assert_allclose(G[:2, 0], wi @ np.array([gx, gy]), atol=1e-15)
    P0 = np.diag([25.0, 25.0, 0.01, 0.01])
    qp, qb, qw = 0.05**2, 0.01**2, 5e-5
    cfg = JointConfig()
    assert (cfg.position_noise, cfg.bias_noise, cfg.turn_rate_noise) == (qp, qb, qw)
    Q = np.zeros((4, 4))
    for i in (0, 1):
        Q[i, i] = qp * dt + qb * dt**3 / 3
        Q[i, i + 2] = Q[i + 2, i] = qb * dt**2 / 2
        Q[i + 2, i + 2] = qb * dt
    Q[1, 1] += qw * dt * L**2  # turn-rate error at q = (-L, 0): lever arm (qy, -qx) = (0, L)
    np.testing.assert_allclose(process_noise(cfg, dt, (-L, 0.0)), Q, atol=1e-18)
    np.testing.assert_allclose(f.covariance(), F @ P0 @ F.T + Q, atol=1e-12)


def test_the_prediction_is_filterpys_bit_for_bit() -> None:
    # _propagate does KalmanFilter.predict's numpy operations itself: the same bits
    from filterpy.kalman import KalmanFilter

    f = make()
    rng = np.random.default_rng(9)
    for _ in range(50):
        inp = JointInputs(*rng.uniform(-1.0, 1.0, 4))
        x = rng.normal(0.0, 10.0, (4, 1))
        a = rng.normal(0.0, 1.0, (4, 4))
        P = a @ a.T
        dt = float(rng.uniform(0.01, 4.0))
        kf = KalmanFilter(dim_x=4, dim_z=1)
        kf.x, kf.P = x, P
        F, G = transition(inp, VF, dt)
        kf.predict(u=G, B=np.eye(4), F=F, Q=process_noise(f.cfg, dt, (x[0, 0], x[1, 0])))
        x1, P1 = f._propagate(x, P, inp, dt)
        assert x1.tobytes() == kf.x.tobytes() and P1.tobytes() == kf.P.tobytes()


def test_turn_rate_noise_acts_along_the_lever_arm() -> None:
    """A turn-rate error d_omega moves q by d_omega (qy, -qx) per second: at q = (3, 4) the
    added covariance is qw dt (4, -3)(4, -3)'."""
    cfg = JointConfig(position_noise=1e-9, bias_noise=1e-9, turn_rate_noise=0.01)
    extra = process_noise(cfg, 0.5, (3.0, 4.0)) - process_noise(cfg, 0.5)
    np.testing.assert_allclose(extra[:2, :2], 0.005 * np.array([[16.0, -12.0], [-12.0, 9.0]]),
                               atol=1e-15)
    np.testing.assert_array_equal(extra[2:], 0.0)


def test_without_turn_the_step_is_the_straight_line_one() -> None:
    """omega = 0: F = [[I, dt I], [0, I]], G = dt (g, 0); the bias adds dt b."""
    inp = JointInputs(surge=0.7, heading=0.3, psi_f=0.0, omega=0.0)
    F, G = transition(inp, VF, 2.0)
    want = np.eye(4)
    want[0, 2] = want[1, 3] = 2.0
    np.testing.assert_array_equal(F, want)
    np.testing.assert_allclose(G[:, 0], [2 * (0.7 * math.cos(0.3) - VF),
                                         2 * 0.7 * math.sin(0.3), 0, 0], atol=1e-15)


def test_frame_conventions_in_ned() -> None:
    """A fixed NED point in a formation that turns clockwise, and a follower heading 90 deg
    to starboard of the formation, seen through the model match the NED geometry:
    frame coordinates of an NED offset (dn, de) are (cos psi_f dn + sin psi_f de,
    -sin psi_f dn + cos psi_f de)."""
    def frame(dn: float, de: float, psi_f: float) -> tuple[float, float]:
        return (math.cos(psi_f) * dn + math.sin(psi_f) * de,
                -math.sin(psi_f) * dn + math.cos(psi_f) * de)

    # formation at rest (v_f = 0), turning clockwise at 0.1 rad/s for 3 s: a point 10 m
    # south of the (fixed) midpoint, behind it at psi_f = 0, drifts to starboard
    F, G = transition(JointInputs(0.0, 0.0, 0.0, 0.1), 0.0, 3.0)
    q = (F @ np.array([[-10.0], [0.0], [0.0], [0.0]]) + G)[:2, 0]
    np.testing.assert_allclose(q, frame(-10.0, 0.0, 0.3), atol=1e-12)
    assert q[1] > 0.0
    # follower heading east at 1 m/s while the formation heads north (v_f = 0): starboard
    F, G = transition(JointInputs(1.0, math.pi / 2, 0.0, 0.0), 0.0, 1.0)
    np.testing.assert_allclose(G[:2, 0], frame(0.0, 1.0, 0.0), atol=1e-15)
    # leader 2 is the port one: at psi_f = 0 (north), port is west (de < 0)
    assert frame(0.0, -D / 2, 0.0) == pytest.approx(P2)


# --- range update --------------------------------------------------------------------------


def test_one_range_update_by_hand() -> None:
    """Plain EKF update (iterations = 1) at the head, inside the gate: H = ((qx - px)/r,
    (qy - py)/r, 0, 0) at the prior, S = H P H' + R, K = P H' / S, x += K y, Joseph P."""
    f = make(iterations=1, prior_position_sigma=1.0, prior_bias_sigma=0.1)
    f.start(0.0, STILL)
    z = 13.5
    dec = f.update(2, 0.0, z)
    # prior (-L, 0), leader 2 at (0, -d/2): r = d (the goal is on the triangle)
    hx, hy = -L / D, 0.5
    assert range_and_jacobian(np.array([[-L], [0.0], [0], [0]]), P2)[1][0, :2] == pytest.approx(
        [hx, hy])
    s = 1.0 * (hx**2 + hy**2) + 0.4**2  # P = diag(1, 1, 0.01, 0.01), R = 0.16
    assert dec.accepted and dec.kind == "ungated" and not dec.iterated
    assert dec.s == pytest.approx(s) and dec.innovation == pytest.approx(z - D)
    k = np.array([hx, hy, 0.0, 0.0]) / s
    np.testing.assert_allclose(f.state(0.0), [-L, 0, 0, 0] + k * (z - D), atol=1e-12)
    H = np.array([[hx, hy, 0.0, 0.0]])
    ikh = np.eye(4) - k[:, None] @ H
    P0 = np.diag([1.0, 1.0, 0.01, 0.01])
    np.testing.assert_allclose(f.covariance(),
                               ikh @ P0 @ ikh.T + 0.16 * k[:, None] @ k[None, :], atol=1e-12)


def test_iterated_update_reaches_the_map_of_one_range() -> None:
    """After a first range from leader 3 (which leaves the 5 m prior elongated across its
    line of sight), a 3 m innovation from leader 2: the IEKF's Gauss-Newton steps bring the
    gradient of the MAP cost |x - x0|^2_P0 + (z - h(x))^2 / R down by orders of magnitude
    against the single EKF step."""
    def grad(x: np.ndarray, x0: np.ndarray, p0: np.ndarray, z: float) -> np.ndarray:
        h, H = range_and_jacobian(x[:, None], P2)
        return np.linalg.solve(p0, x - x0) - H[0] * (z - h) / 0.16

    out = {}
    for n in (1, 3):
        f = make(iterations=n)
        f.start(0.0, STILL)
        f.update(3, 0.0, D)
        x0, p0 = f.state(0.0), f.covariance()
        assert f.update(2, 0.0, D - 3.0).iterated == (n > 1)  # one of the first: iterated
        out[n] = np.linalg.norm(grad(f.state(0.0), x0, p0, D - 3.0))
    assert out[3] < 1e-3 * out[1]


# --- scenarios ------------------------------------------------------------------------------


@dataclass
class Scenario:
    """A true follower moving in the formation frame (straight formation at v_f) with its
    surge and heading and a constant current (the true bias); ranges every 2 s alternating
    leaders 2, 3, dated at t_k, delivered 0.6 s later; the filter stepped at 10 Hz."""

    f: JointRangeFilter
    q: np.ndarray  # true position [m]
    bias: np.ndarray  # true velocity bias (current) [m/s]
    rng: np.random.Generator
    sigma: float = 0.3
    t: float = 0.0
    k: int = 0  # next range index
    dz: float = 0.0  # true vertical offset follower - leader transducers [m]: slant ranges
    dz_told: float | None = None  # the offset the filter is given (None: the true one)
    dz_sigma: float = 0.0  # std of the depth reading's error [m], told as its variance

    def inputs(self, t: float) -> JointInputs:
        return JointInputs(surge=VF + 0.05 * math.sin(t / 7.0),
                           heading=0.08 * math.sin(t / 11.0), psi_f=0.0, omega=0.0)

    def run(self, t_end: float, extra: dict[int, float] | None = None,
            lost: set[int] | None = None) -> list[float]:
        """Advance to ``t_end``; range k gets ``extra[k]`` [m] added (an outlier) or is
        lost if k is in ``lost``. Returns the position error after each tick [m]."""
        # (t_deliver, leader, t_mid, z, dz, dz_var)
        pending: list[tuple[float, int, float, float, float, float]] = []
        errors = []
        while self.t < t_end - 1e-9:
            inp = self.inputs(self.t)
            self.f.step(self.t, inp)
            for item in [p for p in pending if p[0] <= self.t + 1e-9]:
                pending.remove(item)
                self.f.update(*item[1:])
            errors.append(float(np.hypot(*(self.f.state(self.t)[:2] - self.q))))
            if abs(self.t - 2.0 * self.k) < 1e-9:
                leader = 2 if self.k % 2 == 0 else 3
                h = true_range(tuple(self.q), leader)
                r = h if self.dz == 0.0 else math.hypot(h, self.dz)
                z = r + self.sigma * self.rng.standard_normal()
                z += (extra or {}).get(self.k, 0.0)
                told = self.dz if self.dz_told is None else self.dz_told
                if self.dz_sigma > 0.0:
                    told += self.dz_sigma * self.rng.standard_normal()
                if self.k not in (lost or set()):
                    pending.append((self.t + 0.6, leader, self.t, z, told, self.dz_sigma**2))
                self.k += 1
            rel = inp.heading - inp.psi_f
            vel = np.array([inp.surge * math.cos(rel) - VF, inp.surge * math.sin(rel)])
            self.q = self.q + 0.1 * (vel + self.bias)
            self.t = round(self.t + 0.1, 9)
        return errors


def scenario(q0: tuple[float, float], bias: tuple[float, float] = (0.04, -0.03),
             **cfg: object) -> Scenario:
    """True follower at ``q0`` [m] with a current ``bias`` [m/s]; the filter at the goal."""
    f = make(**cfg)
    f.start(0.0, JointInputs(VF, 0.0, 0.0, 0.0))
    return Scenario(f, np.array(q0, float), np.array(bias, float), np.random.default_rng(7))


def test_losses_then_an_outlier_burst_do_not_derail_it() -> None:
    """Converge for 60 s, lose four ranges in a row (10 s without a range from each
    leader, as 40 % loss gives a few times a mission), then a burst of four multipath
    outliers (+3 to +6 m, two per leader in a row): the gate rejects the burst, although
    the covariance has grown over the gap, and the estimate stays within 0.6 m of the
    truth throughout; the bias has learnt the current."""
    sc = scenario((-L + 1.0, -1.5))
    sc.run(60.0)
    f = sc.f
    assert f.state(sc.t)[2:] == pytest.approx(sc.bias, abs=0.03)
    before = f.stats.rejected
    k0 = sc.k
    lost = set(range(k0, k0 + 4))
    burst = {k0 + 4 + i: 3.0 + i for i in range(4)}
    errors = sc.run(100.0, extra=burst, lost=lost)
    assert max(errors) < 0.6
    assert f.stats.rejected - before == 4  # every outlier, and no true range
    assert errors[-1] < 0.4


def test_short_ranges_recover_a_wrong_confident_state() -> None:
    """A confident prior (0.3 m) 3 m behind the truth: the ranges are ~2.6 m shorter than
    predicted, far outside the gate. Too short cannot be multipath: the covariance is
    inflated and they are fused, and the estimate is right after a few ranges."""
    sc = scenario((-L + 3.0, 0.0), prior_position_sigma=0.3, ungated_first=0)
    kinds = []
    errors = []
    for k in range(6):
        errors += sc.run(2.0 * (k + 1))
        kinds.append(None if sc.f.last_decision is None else sc.f.last_decision.kind)
    assert kinds[0] == "short"  # the first range (fused at t = 0.6 s)
    assert sc.f.stats.inflated >= 1 and sc.f.stats.rejected == 0
    assert errors[-1] < 0.6


def test_long_ranges_are_rejected_then_forced_after_three() -> None:
    """A confident prior 5 m *ahead* of the truth, with (almost) no process noise so the
    gate cannot grow: the ranges are 4.5 m too long, like multipath. Three in a row from
    each leader are rejected, the fourth is inflated for and fused ("forced"), and the
    estimate recovers."""
    sc = scenario((-L - 5.0, 0.0), bias=(0.0, 0.0), prior_position_sigma=0.3,
                  prior_bias_sigma=0.01, position_noise=1e-6, bias_noise=1e-8,
                  ungated_first=0)
    kinds = []
    errors = []
    for k in range(12):
        errors += sc.run(2.0 * (k + 1))
        kinds.append(None if sc.f.last_decision is None else sc.f.last_decision.kind)
    assert kinds[:7] == ["rejected"] * 6 + ["forced"]
    assert sc.f.leader_stats(2).rejected == 3 and sc.f.leader_stats(3).rejected == 3
    assert errors[-1] < 0.6


def widened(**cfg: object) -> JointRangeFilter:
    """A filter that fused four exact ranges at the goal (0-6 s), then heard nothing until
    36 s: its covariance has grown over 30 s of losses."""
    f = make(**cfg)
    f.start(0.0, STILL)
    for k in range(4):
        f.step(2.0 * k, STILL)
        f.update(2 if k % 2 == 0 else 3, 2.0 * k, D)
    f.step(36.0, STILL)
    return f


def test_the_long_gate_does_not_open_with_the_covariance() -> None:
    """After 30 s without ranges the covariance allows a 3.5 m longer range inside
    3 sqrt(S). Without the bounded step (long_step_max inf) gate_max_excess (3 m) rejects
    it, and without the cap either it is fused whole; with the bound (the default) it moves
    the predicted range by long_step_max only."""
    for cap, bound, kind in ((3.0, math.inf, "rejected"), (1e6, math.inf, "gated"),
                             (3.0, 0.8, "bounded")):  # no cap: 1e6 m (inf is refused)
        f = widened(gate_max_excess=cap, long_step_max=bound)
        before = f.ranges(36.0)[0]
        dec = f.update(2, 36.0, D + 3.5)
        assert 3.0 * math.sqrt(dec.s) > 3.5  # the plain gate would let it in
        assert dec.kind == kind
        step = f.ranges(36.0)[0] - before
        if kind == "bounded":
            assert step == pytest.approx(0.8, abs=0.05)
        elif kind == "gated":
            assert step > 2.0


def test_a_long_range_in_a_wide_covariance_moves_the_estimate_a_bounded_step() -> None:
    """After 30 s without ranges the covariance is wide and a 2 m longer range (multipath,
    or a drift) is inside the gate: it moves the predicted range to that leader by
    long_step_max (0.8 m), where the plain update (long_step_max inf) takes most of the
    2 m; a run of long ranges (a real drift of 2 m) is followed within a few of them."""
    steps = {}
    for cap in (0.8, math.inf):
        f = widened(long_step_max=cap)
        before = f.ranges(36.0)[0]
        dec = f.update(2, 36.0, D + 2.0)
        assert dec.accepted and dec.kind == ("bounded" if cap < math.inf else "gated")
        steps[cap] = f.ranges(36.0)[0] - before
        if cap < math.inf:
            assert f.stats.bounded == 1
            for k in range(1, 4):  # the drift is real: the next ranges say the same
                f.step(36.0 + 4.0 * k, STILL)
                f.update(2, 36.0 + 4.0 * k, D + 2.0)
            assert f.ranges(48.0)[0] == pytest.approx(D + 2.0, abs=0.4)
    assert steps[0.8] == pytest.approx(0.8, abs=0.05)
    assert steps[math.inf] > 1.4


def test_the_prior_picks_the_mirror_behind_the_leaders() -> None:
    """Both ranges exactly d fit the goal and its mirror in front of the leaders equally;
    the prior at the goal keeps the estimate behind, also from an off-goal start."""
    f = make()
    assert f.goal == pytest.approx((-L, 0.0))
    f.start(0.0, STILL)
    for k in range(20):
        f.step(2.0 * k, STILL)
        f.update(2 if k % 2 == 0 else 3, 2.0 * k, D)
    qx, qy = f.state(40.0)[:2]
    assert qx == pytest.approx(-L, abs=0.05) and qy == pytest.approx(0.0, abs=0.05)
    assert f.ranges(40.0) == pytest.approx((D, D), abs=0.05)
    sc = scenario((-L + 2.0, 3.0), prior_position_sigma=5.0)
    sc.sigma = 0.0
    errors = sc.run(40.0)
    assert sc.f.state(sc.t)[0] < 0.0 and errors[-1] < 0.2


def test_a_range_is_fused_at_its_midpoint_not_at_arrival() -> None:
    """Back-dating: a range dated t_mid = 4.33 s fused when the head is at 5.0 s gives the
    state a filter gets by stepping to t_mid, fusing and stepping on with the same inputs;
    fusing the same range at its arrival time gives another."""
    inputs = [JointInputs(0.2 + 0.01 * k, 0.01 * k, 0.0, 0.003) for k in range(51)]

    def ticks(f: JointRangeFilter, t_end: float, start: int = 1) -> None:
        for k in range(start, round(t_end * 10) + 1):
            f.step(k / 10.0, inputs[k])

    late = make()  # head at 5.0 s when the range arrives
    late.start(0.0, inputs[0])
    ticks(late, 5.0)
    late.update(3, 4.33, 12.0)
    live = make()  # fuses at 4.33 s as it happens
    live.start(0.0, inputs[0])
    ticks(live, 4.3)
    live.step(4.33, inputs[43])  # the held input of the 4.3 s tick
    live.update(3, 4.33, 12.0)
    ticks(live, 5.0, start=44)
    np.testing.assert_allclose(late.state(5.0), live.state(5.0), atol=1e-12)
    np.testing.assert_allclose(late.covariance(), live.covariance(), atol=1e-12)
    at_arrival = make()
    at_arrival.start(0.0, inputs[0])
    ticks(at_arrival, 5.0)
    at_arrival.update(3, 5.0, 12.0)
    assert np.linalg.norm(at_arrival.state(5.0)[:2] - late.state(5.0)[:2]) > 0.05


def test_history_is_bounded_and_older_ranges_use_its_oldest_state() -> None:
    """With 6 s of history at t = 20 s, a range dated 14.5 s is fused at its time, one
    dated 3 s (17 s old) at the oldest state kept (14 s), and counted."""
    f = make(history=6.0)
    f.start(0.0, STILL)
    for k in range(1, 201):
        f.step(k / 10.0, STILL)
    assert f.update(2, 14.5, D).accepted and f.stats.too_old == 0
    assert f.update(3, 3.0, D).accepted and f.stats.too_old == 1
    assert f.t_fused(3) == pytest.approx(14.0)


def test_bias_is_clamped() -> None:
    f = make(bias_max=0.3, prior_bias_sigma=10.0, iterations=1, ungated_first=10)
    f.start(0.0, STILL)
    f.step(1.0, STILL)  # a bias of b moves q by b over 1 s: a 50 m range jump asks for 50 m/s
    f.update(2, 1.0, D + 50.0)
    assert np.all(np.abs(f.state(1.0)[2:]) <= 0.3 + 1e-12)


def test_config_is_cheap_and_checked() -> None:
    with pytest.raises(ValueError, match="inflate_sigmas"):
        JointConfig(inflate_sigmas=4.0, gate_sigmas=3.0)
    with pytest.raises(ValueError, match="gate_max_excess"):
        JointConfig(gate_max_excess=1.0, gate_min_excess=1.2)
    with pytest.raises(ValueError):
        JointConfig(range_sigma=0.0)


def test_a_start_from_the_robust_fit_gates_from_the_first_range() -> None:
    """Started at a fit's position and covariance (not the goal prior): no range skips the
    gate, so a multipath first range is rejected, and the leaders count as heard when the
    fit heard them."""
    f = make()
    q = (-14.0, 1.0)
    cov = np.array([[0.3, 0.05], [0.05, 0.2]])
    f.start(0.0, STILL, position=q, cov=cov, heard={2: -2.0, 3: 0.0})
    assert tuple(f.state(0.0)[:2]) == pytest.approx(q)
    assert f.covariance()[:2, :2] == pytest.approx(cov)
    assert (f.t_fused(2), f.t_fused(3)) == (-2.0, 0.0)
    assert f.ready  # both ranges predicted at once: the follower's law runs on them
    d = f.update(2, 0.0, true_range(q, 2) + 8.0)
    assert not d.accepted and d.kind == "rejected"
    assert f.update(3, 0.0, true_range(q, 3) + 0.2).kind == "gated"
    # the goal prior still lets its first ranges through ungated
    g = make()
    g.start(0.0, STILL)
    assert g.update(2, 0.0, D + 8.0).kind == "ungated"


# --- slant ranges (issue 17: the follower under water) -------------------------------------


def test_one_slant_range_update_by_hand() -> None:
    """Plain EKF update with the follower dz = 10 m below the leader's transducer: the
    predicted range is sqrt(d^2 + dz^2), H = (q - p)/r (the horizontal part shrunk by h/r),
    R = sigma^2 + (dz/r)^2 dz_var + (k u'Pu)^2 / 2 with k = dz^2 / r^3, P = diag(1, 1)."""
    f = make(iterations=1, prior_position_sigma=1.0, prior_bias_sigma=0.1)
    f.start(0.0, STILL)
    dz, dz_var = 10.0, 0.05**2
    r = math.sqrt(D**2 + dz**2)
    z = r + 0.5
    dec = f.update(2, 0.0, z, dz=dz, dz_var=dz_var)
    hx, hy = -L / r, 0.5 * D / r
    k2 = (dz**2 / r**3) ** 2
    R = 0.4**2 + (dz / r) ** 2 * dz_var + 0.5 * k2 * 1.0  # u'Pu = 1 for P = I
    s = hx**2 + hy**2 + R
    assert dec.accepted and dec.kind == "ungated"
    assert dec.s == pytest.approx(s, rel=1e-12) and dec.innovation == pytest.approx(0.5)
    k = np.array([hx, hy, 0.0, 0.0]) / s
    np.testing.assert_allclose(f.state(0.0), [-L, 0, 0, 0] + k * 0.5, atol=1e-12)
    H = np.array([[hx, hy, 0.0, 0.0]])
    ikh = np.eye(4) - k[:, None] @ H
    P0 = np.diag([1.0, 1.0, 0.01, 0.01])
    np.testing.assert_allclose(f.covariance(), ikh @ P0 @ ikh.T + R * k[:, None] @ k[None, :],
                               atol=1e-12)
    # the state and its predicted ranges stay horizontal
    assert f.ranges(0.0)[0] == pytest.approx(math.hypot(*(f.state(0.0)[:2] - np.array(P2))))


def test_a_zero_offset_gives_the_surface_numbers_bit_for_bit() -> None:
    """dz = 0, even with a depth variance, is the 2-D filter of before: on a scenario with
    noise, outliers (rejected, bounded, inflated) and losses, the state and covariance are
    equal to the last bit to those of the calls without dz, and to the numbers the filter
    gave before slant ranges existed (pinned from main at 016baa4)."""

    class AtZero(JointRangeFilter):  # every range told dz = 0 with a 5 cm depth sigma
        def update(self, leader: int, t: float, z: float, dz: float = 0.0,
                   dz_var: float = 0.0) -> object:
            return super().update(leader, t, z, 0.0, 0.05**2)

    outcome = []
    for told in (False, True):
        sc = scenario((-L + 1.0, -1.5))
        if told:
            sc.f = AtZero(JointConfig(), D, VF)
            sc.f.start(0.0, JointInputs(VF, 0.0, 0.0, 0.0))
        sc.run(100.0, extra={10: 4.0, 11: 3.0, 20: -3.0, 30: 2.0}, lost={15, 16, 17})
        outcome.append((sc.f.state(sc.t), sc.f.covariance(), sc.f.stats))
    (x0, p0, st0), (x1, p1, st1) = outcome
    np.testing.assert_array_equal(x0, x1)
    np.testing.assert_array_equal(p0, p1)
    assert st0 == st1 and (st0.rejected, st0.bounded, st0.inflated) == (5, 1, 2)
    np.testing.assert_array_equal(x0, [
        -6.052276032796106, -3.947765533722675, 0.03228158053168829, -0.05296482788690178])
    assert (p0[0, 0], p0[1, 1], p0[0, 1]) == (
        0.14024876487402563, 0.13818904199000318, -0.03007337792117388)


def _depth_rms(dz: float, told: float | None = None, seeds: range = range(3)) -> float:
    """RMS position error [m] over 60-120 s of the scenario (no current, so the follower
    stays near the goal) with the follower ``dz`` below the leaders' transducers, a 5 cm
    depth sensor, and the filter told ``told`` (None: the true offset), mean over seeds."""
    out = []
    for seed in seeds:
        sc = scenario((-L + 1.0, -1.5), bias=(0.0, 0.0))
        sc.rng = np.random.default_rng(seed)
        sc.dz, sc.dz_told, sc.dz_sigma = dz, told, 0.05 if dz else 0.0
        errors = sc.run(120.0)
        out.append(math.sqrt(float(np.mean(np.square(errors[600:])))))
    return float(np.mean(out))


@pytest.mark.parametrize("dz", [5.0, 10.0, 20.0])
def test_at_depth_the_position_is_as_good_as_the_geometry_allows(dz: float) -> None:
    """The follower 5, 10, 20 m deep with slant ranges and its depth: the position error is
    the surface's, times at most the noise amplification r/h at the goal (1.07, 1.26,
    1.83), and under 0.6 m (measured: 0.34, 0.39, 0.50 m against 0.32 m at the surface)."""
    surface = _depth_rms(0.0)
    deep = _depth_rms(dz)
    assert deep <= math.hypot(D, dz) / D * surface + 0.02
    assert deep < 0.6


def test_slant_ranges_taken_as_horizontal_put_the_follower_metres_off() -> None:
    """The feature matters: 10 m deep, the filter told dz = 0 puts the follower where the
    horizontal ranges would be the slant ones, about 4 m behind the truth (the trilaterated
    slant ranges), against 0.4 m with the offset."""
    from medusa_onboard.estimation.trilateration import trilaterate

    sc = scenario((-L + 1.0, -1.5), bias=(0.0, 0.0))
    sc.dz, sc.dz_told = 10.0, 0.0
    errors = sc.run(120.0)
    wrong = math.sqrt(float(np.mean(np.square(errors[600:]))))
    q = tuple(sc.q)
    expect = trilaterate(math.hypot(true_range(q, 2), 10.0),
                         math.hypot(true_range(q, 3), 10.0), D)
    assert expect is not None
    assert np.hypot(*(sc.f.state(sc.t)[:2] - expect[:2])) < 0.5
    assert wrong > 3.5 and wrong > 8.0 * _depth_rms(10.0)


def _under_leader(seed: int, offset: tuple[float, float], dz: float = 10.0,
                  t_end: float = 200.0) -> tuple[JointRangeFilter, Scenario]:
    """The follower straight under leader 2 (h = 0), dz below it, the filter started at
    ``offset`` [m] from the truth with 2 m per axis (a robust start's), both leaders
    heard; ranges with 0.3 m noise, so about half of leader 2's are shorter than dz."""
    f = make()
    q0 = P2
    f.start(0.0, STILL, position=(q0[0] + offset[0], q0[1] + offset[1]),
            cov=np.eye(2) * 4.0, heard={2: 0.0, 3: 0.0})
    sc = Scenario(f, np.array(q0), np.zeros(2), np.random.default_rng(seed))
    sc.dz, sc.dz_sigma = dz, 0.05
    sc.run(t_end)
    return f, sc


def test_under_a_leader_the_filter_invents_no_horizontal_information() -> None:
    """Straight under leader 2 at 10 m, neither range says anything about qx (along the
    formation) to first order at the truth: dr/dqx = qx / r = 0 for both leaders. What
    leader 2's N ranges do hold is h^2 = r^2 - dz^2 to 2 r sigma / sqrt(N), so qx to about
    the square root of that (slant.horizontal_sigma of their mean: 0.9 m for 50 ranges).
    Over 200 s and 12 seeds the qx sigma stays above that (it is under 0.5 m beside the
    leaders, as deep), the errors are consistent with the covariance (mean NEES at most its
    2 degrees of freedom), and nothing is NaN."""
    from medusa_onboard.estimation.slant import horizontal_sigma

    nees, sd_x = [], []
    for seed in range(12):
        f, sc = _under_leader(seed, (1.5, 0.5) if seed % 2 else (-2.0, 1.0))
        x, P = f.state(sc.t)[:2], f.covariance()[:2, :2]
        assert np.all(np.isfinite(x)) and np.all(np.isfinite(P))
        err = x - sc.q
        nees.append(float(err @ np.linalg.solve(P, err)))
        sd_x.append(math.sqrt(P[0, 0]))
    n = f.leader_stats(2).fused
    assert n >= 45
    assert min(sd_x) > horizontal_sigma(10.0, 10.0, sc.sigma / math.sqrt(n), 0.0)
    assert float(np.mean(nees)) < 2.0 and max(nees) < 13.8  # chi2(2) at 0.999
    sc = scenario((-L + 1.0, -1.5), bias=(0.0, 0.0))  # beside the leaders, as deep
    sc.dz = 10.0
    sc.run(200.0)
    assert math.sqrt(sc.f.covariance()[0, 0]) < 0.5


def test_a_range_shorter_than_the_depth_offset_is_fused_without_harm() -> None:
    """Exactly under the leader (H = 0), and 1.5 m beside it: a range of 5 m with dz = 10 m
    fits no position. It is a short range: inflated and fused, but the position variance
    grows by no more than the surface would add ((y / inflate_sigmas)^2) and the estimate
    moves less than a metre; no NaN."""
    for offset in ((0.0, 0.0), (1.5, 0.0)):
        f = make()
        f.start(0.0, STILL, position=(P2[0] + offset[0], P2[1] + offset[1]),
                cov=np.eye(2) * 0.25, heard={2: 0.0, 3: 0.0})
        before = f.state(0.0)[:2]
        p_before = f.covariance()[:2, :2]
        dec = f.update(2, 0.0, 5.0, dz=10.0, dz_var=0.0025)
        assert dec.accepted and dec.kind == "short"
        x, P = f.state(0.0), f.covariance()
        assert np.all(np.isfinite(x)) and np.all(np.isfinite(P))
        assert np.linalg.norm(x[:2] - before) < 1.0
        assert np.trace(P[:2, :2]) <= np.trace(p_before) + 2 * dec.innovation**2 + 1e-9
        if offset == (0.0, 0.0):  # no horizontal direction to move along
            np.testing.assert_array_equal(x[:2], before)


def test_bad_depth_offsets_are_refused() -> None:
    f = make()
    f.start(0.0, STILL)
    for dz, var in ((math.nan, 0.0), (1.0, -0.1), (math.inf, 0.0)):
        with pytest.raises(ValueError, match="dz"):
            f.update(2, 0.0, D, dz=dz, dz_var=var)
    assert f.stats.fused == 0


def test_at_depth_the_gate_still_rejects_a_multipath_burst() -> None:
    """The losses-then-burst scenario 10 m deep: multipath lengthens the slant range, and
    the gate works in slant-range units, so the four outliers (+3 to +6 m) are rejected
    and no true range; the estimate stays near the truth (the geometry's r / h costs a
    little: 0.9 m at worst, against 0.43 m at the surface)."""
    sc = scenario((-L + 1.0, -1.5))
    sc.dz, sc.dz_sigma = 10.0, 0.05
    sc.run(60.0)
    f = sc.f
    before = f.stats.rejected
    k0 = sc.k
    burst = {k0 + 4 + i: 3.0 + i for i in range(4)}
    errors = sc.run(100.0, extra=burst, lost=set(range(k0, k0 + 4)))
    assert f.stats.rejected - before == 4 and f.stats.rejected == 4
    assert max(errors) < 1.2 and errors[-1] < 0.6
