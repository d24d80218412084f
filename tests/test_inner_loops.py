"""Inner loops and thrust allocation, alone and in closed loop with MedusaDynamics.

Closed loop: world at dt = 0.01 s (0.345 s thruster delay included), controller at 10 Hz,
measurements are the true states. Bounds below are the measured figures with a margin
(measured values in the comments).
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable

import pytest
from pydantic import ValidationError

from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.control.inner_loops import InnerLoopGains, InnerLoops, allocate
from medusa_onboard.control.vehicle_model import Thrusters, VehicleModel
from sitl.physics.dynamics import MedusaDynamics

MODEL = VehicleModel()
TH = MODEL.thrusters
DT_WORLD = 0.01
EVERY = 10  # controller at 10 Hz


class Trace:
    def __init__(self) -> None:
        self.t: list[float] = []
        self.u: list[float] = []
        self.psi: list[float] = []
        self.r: list[float] = []
        self.x: list[float] = []
        self.y: list[float] = []


def closed_loop(
    seconds: float,
    u_ref: Callable[[float], float],
    psi_ref: Callable[[float], float],
    gains: InnerLoopGains | None = None,
    psi0: float = 0.0,
    u0: float = 0.0,
) -> Trace:
    d = MedusaDynamics(MODEL, 0.0, 0.0, psi0, u=u0, dt=DT_WORLD)
    loops = InnerLoops(gains or InnerLoopGains(), MODEL)
    cmd = (0.0, 0.0)
    tr = Trace()
    for k in range(round(seconds / DT_WORLD)):
        t = k * DT_WORLD
        if k % EVERY == 0:
            cmd = loops.step(EVERY * DT_WORLD, u_ref(t), psi_ref(t), d.u, d.psi, d.r)
        d.step(*cmd)
        tr.t.append(d.t)
        tr.u.append(d.u)
        tr.psi.append(d.psi)
        tr.r.append(d.r)
        tr.x.append(d.x)
        tr.y.append(d.y)
    return tr


def settling_time(ts: list[float], ys: list[float], target: float, band: float) -> float:
    """Last time [s] the signal was outside target +- band."""
    last = 0.0
    for t, y in zip(ts, ys, strict=True):
        if abs(y - target) > band:
            last = t
    return last


# ---------------------------------------------------------------- allocation


def test_allocation_inverts_the_thruster_geometry() -> None:
    tau_u, tau_r = 20.0, 1.5
    p, s = allocate(tau_u, tau_r, TH)
    fp, fs = TH.force(p), TH.force(s)
    assert fp + fs == pytest.approx(tau_u, rel=1e-9)
    assert TH.y_pos * (fp - fs) == pytest.approx(tau_r, rel=1e-9)


def test_positive_torque_means_more_port_thrust() -> None:
    p, s = allocate(0.0, 2.0, TH)
    assert p > 0.0 > s
    assert p == pytest.approx(-s)


@pytest.mark.parametrize(
    ("tau_u", "tau_r"), [(100.0, 0.0), (60.0, 6.0), (-50.0, -9.0), (0.0, 20.0)]
)
def test_saturation_scales_the_whole_force_vector(tau_u: float, tau_r: float) -> None:
    p, s = allocate(tau_u, tau_r, TH)
    fp, fs = TH.force(p), TH.force(s)
    assert max(abs(fp), abs(fs)) == pytest.approx(TH.max_force, rel=1e-9)
    fu, fr = fp + fs, TH.y_pos * (fp - fs)
    # same direction: the achieved (tau_u, tau_r) is a positive multiple of the request
    k = fu / tau_u if tau_u else fr / tau_r
    assert 0.0 < k < 1.0
    assert fu == pytest.approx(k * tau_u, abs=1e-9)
    assert fr == pytest.approx(k * tau_r, abs=1e-9)


def test_forces_inside_the_dead_zone_give_zero_commands() -> None:
    assert allocate(0.2, 0.0, TH) == (0.0, 0.0)
    assert allocate(0.0, 0.0, TH) == (0.0, 0.0)


# ---------------------------------------------------------------- controller alone


def test_zero_references_give_zero_commands() -> None:
    loops = InnerLoops(InnerLoopGains(), MODEL)
    for _ in range(50):
        assert loops.step(0.1, 0.0, 0.0, 0.0, 0.0, 0.0) == (0.0, 0.0)
    assert loops.tau_u_cmd == 0.0 and loops.tau_r_cmd == 0.0


def test_heading_error_turns_the_short_way_round() -> None:
    loops = InnerLoops(InnerLoopGains(), MODEL)
    # at 170 deg, reference -170 deg: the short way is +20 deg, i.e. clockwise
    for _ in range(10):
        p, s = loops.step(0.1, 0.5, math.radians(-170.0), 0.5, math.radians(170.0), 0.0)
    assert loops.tau_r_cmd > 0.0 and p > s
    assert loops.psi_err == pytest.approx(math.radians(20.0))


def test_integrators_and_outputs_stay_bounded_when_the_vehicle_does_not_respond() -> None:
    g = InnerLoopGains()
    loops = InnerLoops(g, MODEL)
    for _ in range(5000):  # 500 s with a stuck vehicle
        loops.step(0.1, 1.0, math.radians(90.0), 0.0, 0.0, 0.0)
    hull = MODEL.hull
    ff = -hull.x_uu * 1.0 * 1.0 - hull.x_u * 1.0
    assert loops.tau_u_cmd <= ff + g.surge_kp * g.surge_err_limit + g.surge_int_limit + 1e-9
    assert abs(loops.tau_r_cmd) <= g.yaw_torque_limit


def test_yaw_rate_reference_respects_the_turning_radius() -> None:
    g = InnerLoopGains()
    loops = InnerLoops(g, MODEL)
    for u in (0.3, 0.5, 1.0):
        loops.reset()
        for _ in range(100):
            loops.step(0.1, u, math.radians(90.0), u, 0.0, 0.0)
            assert abs(loops.r_d) <= u / g.r_min + 1e-12


def test_reset_restarts_from_the_measured_state() -> None:
    loops = InnerLoops(InnerLoopGains(), MODEL)
    for _ in range(30):
        loops.step(0.1, 1.0, 1.0, 0.2, 0.0, 0.0)
    loops.reset()
    loops.step(0.1, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert loops.psi_d == 0.0 and loops.u_d == 0.0 and loops.tau_r_cmd == 0.0


def test_gains_are_validated_and_frozen() -> None:
    with pytest.raises(ValidationError):
        InnerLoopGains(yaw_kp=-1.0)
    with pytest.raises(ValidationError):
        InnerLoopGains(unknown_gain=1.0)
    g = InnerLoopGains()
    with pytest.raises(ValidationError):
        g.yaw_kp = 1.0  # type: ignore[misc]
    dsor = InnerLoopGains.dsor()
    assert (dsor.yaw_kp, dsor.yaw_ki, dsor.yaw_kd) == (0.3, 0.001, 0.02)
    assert (dsor.surge_kp, dsor.surge_ki, dsor.u_ref_max) == (6.034, 0.997, 0.7)


def test_non_positive_dt_is_rejected() -> None:
    with pytest.raises(ValueError):
        InnerLoops(InnerLoopGains(), MODEL).step(0.0, 0.5, 0.0, 0.0, 0.0, 0.0)


# ---------------------------------------------------------------- closed loop: surge


@pytest.mark.parametrize(
    ("u0", "u1", "max_settle"),
    # measured 2 % settling: 4.46 s, 4.27 s, 4.17 s, 4.04 s, 4.35 s
    [(0.0, 0.3, 6.0), (0.0, 0.5, 6.0), (0.0, 1.0, 6.0), (0.5, 1.0, 6.0), (1.0, 0.3, 6.0)],
)
def test_surge_step_settles_within_2_percent(u0: float, u1: float, max_settle: float) -> None:
    t_step = 5.0
    tr = closed_loop(40.0, lambda t: u1 if t >= t_step else u0, lambda t: 0.0, u0=u0)
    after = [(t - t_step, u) for t, u in zip(tr.t, tr.u, strict=True) if t >= t_step]
    ts = [a[0] for a in after]
    us = [a[1] for a in after]
    span = abs(u1 - u0)
    assert settling_time(ts, us, u1, 0.02 * span) < max_settle
    # measured overshoot 0.75 % at most
    if u1 > u0:
        assert max(us) < u1 + 0.02 * span
    else:
        assert min(us) > u1 - 0.02 * span
    assert tr.psi[-1] == pytest.approx(0.0, abs=1e-9)


def test_surge_0_to_05_rise_time() -> None:
    tr = closed_loop(20.0, lambda t: 0.5, lambda t: 0.0)
    t10 = next(t for t, u in zip(tr.t, tr.u, strict=True) if u >= 0.05)
    t90 = next(t for t, u in zip(tr.t, tr.u, strict=True) if u >= 0.45)
    assert 1.0 < t90 - t10 < 3.5  # measured 2.24 s


# ---------------------------------------------------------------- closed loop: heading


@pytest.mark.parametrize(
    ("u", "step_deg", "max_overshoot_deg", "max_settle"),
    # measured overshoot / 2 % settling: 0.05 deg / 16.6 s, -0.05 deg / 16.6 s,
    # 0.05 deg / 6.9 s, 0.01 deg / 26.5 s, 1.8 deg / 11.1 s, 2.4 deg / 8.3 s
    [
        (0.5, 90.0, 1.0, 20.0),
        (0.5, -90.0, 1.0, 20.0),
        (0.5, 30.0, 1.0, 10.0),
        (0.3, 90.0, 1.0, 30.0),
        (1.0, 90.0, 4.0, 15.0),
        (1.0, 30.0, 4.0, 12.0),
    ],
)
def test_heading_step_settles_without_large_overshoot(
    u: float, step_deg: float, max_overshoot_deg: float, max_settle: float
) -> None:
    t_step = 15.0
    target = math.radians(step_deg)
    tr = closed_loop(t_step + 45.0, lambda t: u, lambda t: target if t >= t_step else 0.0)
    sign = math.copysign(1.0, step_deg)
    after = [(t - t_step, p) for t, p in zip(tr.t, tr.psi, strict=True) if t >= t_step]
    degs = [math.degrees(p) for _, p in after]
    overshoot = max(sign * (d - step_deg) for d in degs)
    assert overshoot < max_overshoot_deg
    band = 0.02 * abs(step_deg)
    assert settling_time([a[0] for a in after], degs, step_deg, band) < max_settle
    # no sustained oscillation: the last 10 s stay within 0.2 deg
    tail = degs[-1000:]
    assert max(tail) - min(tail) < 0.2


def test_heading_step_across_north_south_wrap() -> None:
    start = math.radians(170.0)
    target = math.radians(-150.0)  # +40 deg through 180
    tr = closed_loop(40.0, lambda t: 0.5, lambda t: target, psi0=start, u0=0.5)
    assert abs(wrap_pi(tr.psi[-1] - target)) < math.radians(0.5)
    assert all(r >= -0.01 for r in tr.r)  # turned clockwise only, the short way


def test_arc_of_radius_30_m_at_05_m_s() -> None:
    """The leaders' lawnmower turns: psi_ref ramps at u / R, updated at 10 Hz."""
    w = 0.5 / 30.0
    psi0 = 0.0
    tr = closed_loop(140.0, lambda t: 0.5, lambda t: wrap_pi(psi0 + w * round(t, 1)), u0=0.5)
    errs = [abs(wrap_pi(p - (psi0 + w * t))) for t, p in zip(tr.t, tr.psi, strict=True) if t > 40.0]
    assert math.degrees(max(errs)) < 1.0  # measured 0.36 deg (the 0.48 s actuator lag)
    # turning radius from speed over yaw rate, after the entry transient
    radii = [u / r for t, u, r in zip(tr.t, tr.u, tr.r, strict=True) if t > 40.0]
    assert min(radii) > 29.5 and max(radii) < 30.5


def test_saturated_heading_law_jumps_do_not_cause_sustained_oscillation() -> None:
    """psi_ref jumps by up to +-90 deg every 2 s for 50 s, then holds."""
    rng = random.Random(11)
    jumps = [rng.uniform(-math.pi / 2, math.pi / 2) for _ in range(25)]

    def psi_ref(t: float) -> float:
        return wrap_pi(sum(jumps[: min(int(t // 2.0), 25)]))

    tr = closed_loop(100.0, lambda t: 0.5, psi_ref)
    final = psi_ref(100.0)
    tail = [abs(wrap_pi(p - final)) for t, p in zip(tr.t, tr.psi, strict=True) if t > 80.0]
    assert math.degrees(max(tail)) < 0.2  # measured 0.001 deg


def test_combined_surge_and_heading_step_shares_thrust() -> None:
    """Full surge demand and a 90 deg turn at once: allocation scaling, no instability."""
    target = math.radians(90.0)
    tr = closed_loop(60.0, lambda t: 1.0 if t >= 5.0 else 0.3, lambda t: target if t >= 5 else 0)
    assert abs(wrap_pi(tr.psi[-1] - target)) < math.radians(0.5)
    assert tr.u[-1] == pytest.approx(1.0, abs=0.02)


def test_dsor_gains_limit_cycle_with_the_thruster_delay() -> None:
    """The documented reason for retuning: DSOR's yaw PID oscillates on this model."""
    tr = closed_loop(80.0, lambda t: 0.5, lambda t: math.radians(30.0), InnerLoopGains.dsor())
    tail = [math.degrees(p) for p in tr.psi[-3000:]]
    assert max(tail) - min(tail) > 20.0  # measured 53 deg peak to peak, period 4.1 s
    # ... and the same gains settle when the delay is removed (the cause)
    model = VehicleModel(thrusters=Thrusters(delay=0.0))
    d = MedusaDynamics(model, 0.0, 0.0, 0.0)
    loops = InnerLoops(InnerLoopGains.dsor(), model)
    cmd = (0.0, 0.0)
    psis = []
    for k in range(8000):
        if k % EVERY == 0:
            cmd = loops.step(0.1, 0.5, math.radians(30.0), d.u, d.psi, d.r)
        d.step(*cmd)
        psis.append(math.degrees(d.psi))
    assert max(psis[-3000:]) - min(psis[-3000:]) < 0.5
