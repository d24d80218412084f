"""Heave dynamics of the diving follower (sitl.physics.heave): the Heave equation's
analytic terminal speeds, holding depth on the feedforward thrust, the surface limit,
the rated depth recorded, the vertical thruster's efficiency, determinism."""

from __future__ import annotations

import math

import pytest

from medusa_onboard.control.vehicle_model import VehicleModel
from sitl.physics.heave import HeaveDynamics

MODEL = VehicleModel()
HV = MODEL.heave
TH = MODEL.thrusters


def _run(hd: HeaveDynamics, cmd: float, seconds: float, efficiency: float = 1.0) -> None:
    for _ in range(round(seconds / hd.dt)):
        hd.step(cmd, efficiency)


def _terminal_speed(force_down: float) -> float:
    """w [m/s] where (-Z_w - Z_|w|w |w|) w = force_down (the net of thrust and buoyancy)."""
    a, b = -HV.z_ww, -HV.z_w
    s = (-b + math.sqrt(b * b + 4.0 * a * abs(force_down))) / (2.0 * a)
    return math.copysign(s, force_down)


def test_thrusters_off_it_rises_at_the_speed_where_damping_balances_buoyancy():
    hd = HeaveDynamics(MODEL, z=20.0)
    _run(hd, 0.0, 20.0)
    w_expected = _terminal_speed(-HV.buoyancy)  # about -0.065 m/s
    assert w_expected == pytest.approx(-0.0649, abs=1e-3)
    assert hd.w == pytest.approx(w_expected, rel=1e-6)
    assert hd.z < 20.0 - 0.06 * 15.0


def test_full_thrust_dives_at_the_speed_the_thrust_curve_gives():
    hd = HeaveDynamics(MODEL, z=0.0)
    _run(hd, 100.0, 20.0)
    assert hd.w == pytest.approx(_terminal_speed(HV.n_vertical * TH.max_force - HV.buoyancy),
                                 rel=1e-6)
    assert hd.tau_w == pytest.approx(HV.n_vertical * TH.max_force)


def test_the_feedforward_thrust_that_cancels_buoyancy_holds_depth():
    cmd = TH.command(HV.buoyancy / HV.n_vertical)  # each vertical thruster pushes B / n down
    assert cmd > TH.dead_zone_pct
    hd = HeaveDynamics(MODEL, z=10.0)
    _run(hd, cmd, 60.0)
    # only the thruster delay (0.35 s) and motor lag at the start let it rise: 4 cm
    assert hd.z == pytest.approx(10.0, abs=0.05)
    z = hd.z
    _run(hd, cmd, 60.0)
    assert abs(hd.w) < 1e-9
    assert hd.z == pytest.approx(z, abs=1e-6)


def test_the_surface_is_a_hard_limit_it_floats_there():
    hd = HeaveDynamics(MODEL, z=0.3)
    _run(hd, -100.0, 10.0)  # thrust up with buoyancy: it hits the surface and stays
    assert hd.z == 0.0 and hd.w == 0.0
    hd.step(100.0)  # the step that pushes down again leaves the surface downward only
    assert hd.z >= 0.0 and hd.w >= 0.0
    with pytest.raises(ValueError, match="z must be >= 0"):
        HeaveDynamics(MODEL, z=-1.0)


def test_below_the_rated_depth_it_goes_on_and_the_time_is_recorded():
    hd = HeaveDynamics(MODEL, z=HV.max_depth - 0.5)
    assert hd.t_over_max is None
    _run(hd, 100.0, 5.0)
    assert hd.z > HV.max_depth  # no wall: the controller must answer
    assert hd.t_over_max is not None and 0.0 < hd.t_over_max < 5.0
    assert hd.deepest == hd.z


def test_a_weak_vertical_thruster_cannot_hold_depth():
    cmd = TH.command(HV.buoyancy / HV.n_vertical)
    hd = HeaveDynamics(MODEL, z=10.0)
    _run(hd, cmd, 60.0, efficiency=0.5)  # half the thrust: net 2 N up
    assert hd.w == pytest.approx(_terminal_speed(-HV.buoyancy / 2.0), rel=1e-4)
    assert hd.z < 9.0


def test_same_commands_same_states_bit_for_bit():
    runs = []
    for _ in range(2):
        hd = HeaveDynamics(MODEL, z=5.0)
        for k in range(3000):
            hd.step(60.0 * math.sin(k * 0.01))
        runs.append((hd.z, hd.w, hd.tau_w))
    assert runs[0] == runs[1]


def test_idle_at_the_surface_then_a_dive_is_the_same_dive_as_from_a_fresh_start():
    """Floating idle steps are skipped exactly: after any number of them a command
    sequence gives the same states, bit for bit, as from a fresh vehicle."""
    cmds = [0.0] * 10 + [80.0] * 500 + [0.0] * 40 + [-30.0] * 300
    fresh = HeaveDynamics(MODEL)
    idle = HeaveDynamics(MODEL)
    for _ in range(1000):
        idle.step(0.0)
    assert (idle.z, idle.w, idle.steps) == (0.0, 0.0, 1000)
    for c in cmds:
        fresh.step(c)
        idle.step(c)
        assert (idle.z, idle.w, idle.tau_w) == (fresh.z, fresh.w, fresh.tau_w)
    assert fresh.z > 1.0
