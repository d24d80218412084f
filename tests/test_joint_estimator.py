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

    def inputs(self, t: float) -> JointInputs:
        return JointInputs(surge=VF + 0.05 * math.sin(t / 7.0),
                           heading=0.08 * math.sin(t / 11.0), psi_f=0.0, omega=0.0)

    def run(self, t_end: float, extra: dict[int, float] | None = None,
            lost: set[int] | None = None) -> list[float]:
        """Advance to ``t_end``; range k gets ``extra[k]`` [m] added (an outlier) or is
        lost if k is in ``lost``. Returns the position error after each tick [m]."""
        pending: list[tuple[float, int, float, float]] = []  # (t_deliver, leader, t_mid, z)
        errors = []
        while self.t < t_end - 1e-9:
            inp = self.inputs(self.t)
            self.f.step(self.t, inp)
            for item in [p for p in pending if p[0] <= self.t + 1e-9]:
                pending.remove(item)
                self.f.update(item[1], item[2], item[3])
            errors.append(float(np.hypot(*(self.f.state(self.t)[:2] - self.q))))
            if abs(self.t - 2.0 * self.k) < 1e-9:
                leader = 2 if self.k % 2 == 0 else 3
                z = true_range(tuple(self.q), leader) + self.sigma * self.rng.standard_normal()
                z += (extra or {}).get(self.k, 0.0)
                if self.k not in (lost or set()):
                    pending.append((self.t + 0.6, leader, self.t, z))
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


def test_the_long_gate_does_not_open_with_the_covariance() -> None:
    """After 30 s without ranges the covariance allows a 3.5 m longer range inside
    3 sqrt(S). Without the bounded step (long_step_max inf) gate_max_excess (3 m) rejects
    it, and without the cap either it is fused whole; with the bound (the default) it moves
    the predicted range by long_step_max only."""
    for cap, bound, kind in ((3.0, math.inf, "rejected"), (1e6, math.inf, "gated"),
                             (3.0, 0.8, "bounded")):  # no cap: 1e6 m (inf is refused)
        f = make(gate_max_excess=cap, long_step_max=bound)
        f.start(0.0, STILL)
        for k in range(4):
            f.step(2.0 * k, STILL)
            f.update(2 if k % 2 == 0 else 3, 2.0 * k, D)
        f.step(36.0, STILL)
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
        f = make(long_step_max=cap)
        f.start(0.0, STILL)
        for k in range(4):
            f.step(2.0 * k, STILL)
            f.update(2 if k % 2 == 0 else 3, 2.0 * k, D)
        f.step(36.0, STILL)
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
