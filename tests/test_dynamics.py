"""Behaviour of the MEDUSA 3-DOF world model (sitl.physics.dynamics)."""

from __future__ import annotations

import math
import random

import pytest

from medusa_onboard.control.vehicle_model import Thrusters, VehicleModel
from sitl.physics.dynamics import MedusaDynamics

MODEL = VehicleModel()
DT = 0.01


def run(d: MedusaDynamics, seconds: float, port: float, stbd: float, **kw: float) -> None:
    for _ in range(round(seconds / d.dt)):
        d.step(port, stbd, **kw)


def terminal_speed(model: VehicleModel) -> float:
    """Exact straight-line speed for both thrusters at full thrust: d_u(u) u = 2 F_max."""
    a = -model.hull.x_u
    b = -model.hull.x_uu
    f = 2.0 * model.thrusters.max_force
    if b == 0.0:
        return f / a
    return (-a + math.sqrt(a * a + 4.0 * b * f)) / (2.0 * b)


def test_full_thrust_terminal_speed_matches_the_analytic_value() -> None:
    d = MedusaDynamics(MODEL, 0.0, 0.0, 0.0, dt=DT)
    run(d, 60.0, 100.0, 100.0)
    u_exact = terminal_speed(MODEL)
    assert u_exact == pytest.approx(math.sqrt(72.0 / 27.5), rel=1e-4)  # about 1.62 m/s
    assert 1.55 < u_exact < 1.65  # "about 1.6 m/s" (REFERENCE.md section 3)
    assert d.u == pytest.approx(u_exact, abs=1e-4)
    assert d.thrust_port == pytest.approx(36.0, rel=1e-4)
    assert d.tau_u == pytest.approx(2.0 * MODEL.thrusters.max_force)
    # symmetric thrust: straight north, no sway, no yaw
    assert d.v == 0.0 and d.r == 0.0 and d.psi == 0.0 and d.y == 0.0
    assert d.x > 0.0


def test_commands_beyond_100_percent_are_clamped() -> None:
    a = MedusaDynamics(MODEL, 0.0, 0.0, 0.0)
    b = MedusaDynamics(MODEL, 0.0, 0.0, 0.0)
    run(a, 5.0, 100.0, -100.0)
    run(b, 5.0, 250.0, -1e6)
    assert (a.x, a.y, a.psi, a.u, a.v, a.r) == (b.x, b.y, b.psi, b.u, b.v, b.r)


def test_more_port_thrust_turns_clockwise() -> None:
    d = MedusaDynamics(MODEL, 0.0, 0.0, 0.0)
    run(d, 10.0, 60.0, 40.0)
    assert d.thrust_port > d.thrust_stbd > 0.0
    y_pos = MODEL.thrusters.y_pos
    assert d.tau_r == pytest.approx(y_pos * (d.thrust_port - d.thrust_stbd))
    assert d.tau_r > 0.0
    assert d.r > 0.0  # clockwise seen from above
    assert 0.0 < d.psi < math.pi  # heading went from north towards east
    assert d.y > 0.0  # the track curves east (to starboard)
    assert d.v < 0.0  # sways outwards (to port) in a starboard turn
    e = MedusaDynamics(MODEL, 0.0, 0.0, 0.0)
    run(e, 10.0, 40.0, 60.0)
    assert e.r == pytest.approx(-d.r) and e.y == pytest.approx(-d.y)


def test_kinematics_follow_the_heading() -> None:
    d = MedusaDynamics(MODEL, 10.0, -5.0, math.pi / 2, u=1.0)  # heading east
    run(d, 1.0, 0.0, 0.0)
    assert d.y > -5.0 + 0.5
    assert d.x == pytest.approx(10.0, abs=1e-9)
    assert d.u < 1.0  # drag slows it down without thrust


def test_no_thrust_before_the_pure_delay() -> None:
    d = MedusaDynamics(MODEL, 0.0, 0.0, 0.0, dt=DT)
    delay = MODEL.thrusters.delay
    first_thrust_t = None
    while d.t < 1.0:
        d.step(100.0, 100.0)
        if d.t < delay + 1e-12:
            assert d.thrust_port == 0.0 and d.thrust_stbd == 0.0
            assert d.u == 0.0 and d.x == 0.0
        elif first_thrust_t is None and d.thrust_port > 0.0:
            first_thrust_t = d.t
    assert first_thrust_t is not None and first_thrust_t < delay + 0.05
    # first-order motor: about 1 - exp(-1) of the command one time constant later
    d2 = MedusaDynamics(MODEL, 0.0, 0.0, 0.0, dt=DT)
    n = d2.delay_steps + round(1.0 / MODEL.thrusters.pole / DT)
    for _ in range(n):
        d2.step(50.0, 50.0)
    assert d2.pct_port == pytest.approx(50.0 * (1.0 - math.exp(-1.0)), rel=0.03)


@pytest.mark.parametrize("dt", [0.01, 0.002, 0.05])
def test_delay_is_never_shorter_than_specified(dt: float) -> None:
    d = MedusaDynamics(MODEL, 0.0, 0.0, 0.0, dt=dt)
    assert d.delay_steps * dt >= MODEL.thrusters.delay - 1e-9
    assert d.delay_steps * dt < MODEL.thrusters.delay + dt


def test_zero_delay_model_responds_in_the_first_step() -> None:
    model = VehicleModel(thrusters=Thrusters(delay=0.0))
    d = MedusaDynamics(model, 0.0, 0.0, 0.0)
    run(d, 0.05, 100.0, 100.0)
    assert d.thrust_port > 0.0


def test_dead_zone_gives_no_thrust() -> None:
    dz = MODEL.thrusters.dead_zone_pct
    d = MedusaDynamics(MODEL, 0.0, 0.0, 0.0)
    run(d, 5.0, dz - 0.1, -(dz - 0.1))
    assert d.thrust_port == 0.0 and d.thrust_stbd == 0.0
    assert (d.x, d.y, d.u, d.r) == (0.0, 0.0, 0.0, 0.0)
    e = MedusaDynamics(MODEL, 0.0, 0.0, 0.0)
    run(e, 5.0, dz + 0.5, -(dz + 0.5))
    assert e.thrust_port > 0.0 > e.thrust_stbd
    assert e.r > 0.0


@pytest.mark.parametrize("pct", [-100.0, -55.5, -9.0, 0.0, 8.0, 9.0, 33.3, 77.0, 100.0])
def test_steady_thrust_is_the_thruster_curve(pct: float) -> None:
    d = MedusaDynamics(MODEL, 0.0, 0.0, 0.0)
    run(d, 6.0, pct, pct)
    assert d.thrust_port == pytest.approx(MODEL.thrusters.force(pct), rel=1e-9, abs=1e-12)


def test_current_drifts_a_vehicle_without_thrust() -> None:
    d = MedusaDynamics(MODEL, 1.0, 2.0, 0.7)
    run(d, 10.0, 0.0, 0.0, current_n=0.2, current_e=-0.1)
    assert d.x == pytest.approx(1.0 + 2.0, abs=1e-9)
    assert d.y == pytest.approx(2.0 - 1.0, abs=1e-9)
    assert (d.u, d.v, d.r, d.psi) == (0.0, 0.0, 0.0, pytest.approx(0.7))
    assert d.speed_over_ground == pytest.approx(math.hypot(0.2, 0.1))
    assert d.course_over_ground == pytest.approx(math.atan2(-0.1, 0.2))


def test_heading_stays_wrapped() -> None:
    d = MedusaDynamics(MODEL, 0.0, 0.0, 3.0, r=0.5)
    run(d, 2.0, 30.0, 0.0)
    assert -math.pi <= d.psi < math.pi
    assert d.psi < 0.0  # passed through +pi


def _scripted(model: VehicleModel, dt: float, seconds: float, seed: int) -> MedusaDynamics:
    rng = random.Random(seed)
    d = MedusaDynamics(model, 0.0, 0.0, 0.3, dt=dt)
    hold = round(0.5 / dt)
    cmd = (0.0, 0.0)
    for k in range(round(seconds / dt)):
        if k % hold == 0:
            cmd = (rng.uniform(-100.0, 100.0), rng.uniform(-100.0, 100.0))
        d.step(*cmd, current_n=0.05, current_e=0.02)
    return d


def test_deterministic() -> None:
    a = _scripted(MODEL, 0.01, 30.0, seed=7)
    b = _scripted(MODEL, 0.01, 30.0, seed=7)
    assert (a.x, a.y, a.psi, a.u, a.v, a.r) == (b.x, b.y, b.psi, b.u, b.v, b.r)
    assert (a.thrust_port, a.tau_r) == (b.thrust_port, b.tau_r)


def test_integration_at_100_hz_matches_a_ten_times_finer_step() -> None:
    # delay 0.35 s is a whole number of steps at both dt, so only the integrator differs
    model = VehicleModel(thrusters=Thrusters(delay=0.35))
    coarse = _scripted(model, 0.01, 20.0, seed=3)
    fine = _scripted(model, 0.001, 20.0, seed=3)
    assert math.hypot(coarse.x - fine.x, coarse.y - fine.y) < 0.01  # [m]
    assert abs(coarse.psi - fine.psi) < 1e-3  # [rad]
    assert abs(coarse.u - fine.u) < 1e-3


def test_invalid_dt_is_rejected() -> None:
    with pytest.raises(ValueError):
        MedusaDynamics(MODEL, 0.0, 0.0, 0.0, dt=0.0)


def test_a_frame_of_n_steps_is_n_single_steps_bit_for_bit() -> None:
    # the simulator steps a control frame in one call: it must be the very same arithmetic
    rng = random.Random(11)
    one = MedusaDynamics(MODEL, 3.0, -2.0, 2.9, u=0.4, r=0.3)
    frame = MedusaDynamics(MODEL, 3.0, -2.0, 2.9, u=0.4, r=0.3)
    for _ in range(300):
        cmd = (rng.uniform(-130.0, 130.0), rng.uniform(-130.0, 130.0))
        for _ in range(10):
            one.step(*cmd, current_n=0.05, current_e=-0.02)
        frame.step(*cmd, current_n=0.05, current_e=-0.02, n=10)
    state = ("x", "y", "psi", "u", "v", "r", "thrust_port", "thrust_stbd", "tau_u", "tau_r",
             "pct_port", "pct_stbd", "steps")
    assert [getattr(one, k) for k in state] == [getattr(frame, k) for k in state]
    assert (frame.tau_u, frame.tau_r) == MODEL.thrusters.generalised(frame.thrust_port,
                                                                     frame.thrust_stbd)
    assert frame.tau_r != 0.0


def test_thruster_drive_forces_are_the_static_curve_of_the_lagged_command() -> None:
    # ThrusterDrive writes the curve out on its hot path: it must stay Thrusters.force
    from medusa_onboard.control.vehicle_model import ThrusterDrive

    for th in (MODEL.thrusters, Thrusters(delay=0.0, dead_zone_pct=0.0)):
        drive = ThrusterDrive(th, DT)
        rng = random.Random(5)
        seen_dead = seen_clamped = 0
        for k in range(4000):
            if k % 40 == 0:
                cmd = (rng.uniform(-140.0, 140.0), rng.uniform(-12.0, 12.0))
            drive.step(*cmd)
            assert drive.f_port == th.force(drive.pct_port)
            assert drive.f_stbd == th.force(drive.pct_stbd)
            seen_dead += -th.dead_zone_pct < drive.pct_stbd < th.dead_zone_pct
            seen_clamped += abs(drive.pct_port) > 99.0
        assert seen_clamped > 0 and (seen_dead > 0 or th.dead_zone_pct == 0.0)
