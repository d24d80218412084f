"""The formation law on an offset slot (issue 19, medusa_onboard.control.slot_law): the
decoupled errors, the offset point's turn feed-forward, and the paper's law kept."""

from __future__ import annotations

import math

import pytest

from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.control.formation import FormationController, FormationGains
from medusa_onboard.control.slot_law import (
    SQRT3_2,
    decoupled,
    decoupling,
    error_jacobian,
    goal_motion,
    slot_target,
)
from medusa_onboard.guidance.slots import errors_at, ranges_at, slot_errors, slot_from_offset
from medusa_onboard.roles.follower_config import FollowerConfig

D = 13.0
OFFSETS = ((9.0, -4.5), (9.0, 4.5), (18.0, -4.5), (10.0, 0.0), (10.0, -7.0), (19.0, 7.0))
# fleet_k4.toml's and fleet_k6.toml's slots (behind, lateral) [m]


def _target(behind: float, lateral: float):
    s = slot_from_offset("s", behind, lateral, D)
    return s, slot_target(s.r2, s.r3, behind, lateral, D)


def _controller(target, feedforward: bool = False) -> FormationController:
    c = FormationController(FormationGains(turn_feedforward=feedforward), D, target)
    c.xi = 0.5
    return c


@pytest.mark.parametrize("behind, lateral", OFFSETS)
def test_the_jacobian_is_the_errors_derivative(behind, lateral):
    s, _ = _target(behind, lateral)
    a, b, c, e = error_jacobian(behind, lateral, D)
    h = 1e-5
    fwd, back = errors_at(-behind - h, lateral, s), errors_at(-behind + h, lateral, s)
    stbd, port = errors_at(-behind, lateral + h, s), errors_at(-behind, lateral - h, s)
    assert a == pytest.approx((fwd.eps - back.eps) / (2 * h), abs=1e-8)
    assert c == pytest.approx((fwd.delta - back.delta) / (2 * h), abs=1e-8)
    assert b == pytest.approx((stbd.eps - port.eps) / (2 * h), abs=1e-8)
    assert e == pytest.approx((stbd.delta - port.delta) / (2 * h), abs=1e-8)


def test_on_the_papers_apex_the_jacobian_is_diagonal_and_the_decoupling_the_identity():
    a, b, c, e = error_jacobian(SQRT3_2 * D, 0.0, D)
    assert (a, e) == (pytest.approx(SQRT3_2), pytest.approx(-1.0))
    assert (b, c) == (pytest.approx(0.0, abs=1e-15), pytest.approx(0.0, abs=1e-15))
    assert decoupling(SQRT3_2 * D, 0.0, D) == pytest.approx((1.0, 0.0, 0.0, 1.0), abs=1e-12)
    # an offset slot's J is full: the coupling the decoupling removes
    b_fp, c_fp = error_jacobian(9.0, -4.5, D)[1:3]
    assert abs(b_fp) > 0.25 and abs(c_fp) > 0.3


@pytest.mark.parametrize("behind, lateral", OFFSETS)
def test_at_the_slot_the_decoupled_errors_are_zero_and_the_law_holds_course_and_speed(
        behind, lateral):
    s, target = _target(behind, lateral)
    c = _controller(target)
    v, psi = c.step(1.0, s.r2, s.r3, 0.7)
    assert v == pytest.approx(0.5, abs=1e-12) and psi == pytest.approx(0.7, abs=1e-12)


@pytest.mark.parametrize("behind, lateral", OFFSETS)
def test_a_lateral_displacement_gives_no_speed_command_an_along_track_one_no_heading(
        behind, lateral):
    """To first order: with h = 1 cm the decoupled response is O(h^2) while the raw error
    the paper's law would act on is O(h) on an offset slot."""
    s, target = _target(behind, lateral)
    h = 0.01
    for dx, dy in ((0.0, h), (h, 0.0)):  # starboard; ahead (x forward)
        z2, z3 = ranges_at(-behind + dx, lateral + dy, D)
        raw = slot_errors(z2, z3, s)
        eps_c, delta_c = decoupled(target, raw.eps, raw.delta)
        v, psi = _controller(target).step(1.0, z2, z3, 0.0)
        if dy:  # lateral: no speed, a heading that brings it back to port
            assert abs(eps_c) < 5 * h * h and v == pytest.approx(0.5, abs=0.12 * 5 * h * h)
            assert delta_c == pytest.approx(-h, rel=0.02) and psi < 0
        else:  # ahead: slow down, no heading
            assert abs(delta_c) < 5 * h * h and psi == pytest.approx(0.0, abs=5 * h * h)
            assert eps_c == pytest.approx(-SQRT3_2 * h, rel=0.02) and v < 0.5
    if lateral != 0.0:  # the raw errors are coupled there: the test can tell
        raw = errors_at(-behind, lateral + h, s)
        assert abs(raw.eps) > 0.1 * h


def test_the_offset_points_feedforward_is_its_rigid_body_motion():
    """A formation whose midpoint moves at v on a circle of rate omega: the slot point's
    velocity by finite differences of its position against goal_motion."""
    v, omega = 0.5, 1.0 / 60.0  # the paper's half circles: 30 m radius at 0.5 m/s
    for behind, lateral in OFFSETS:
        _, target = _target(behind, lateral)

        def point(t: float, behind: float = behind, lateral: float = lateral
                  ) -> tuple[float, float]:
            psi = omega * t  # NED: north, east; heading clockwise from north
            cn, ce = (v / omega) * math.sin(psi), (v / omega) * (1 - math.cos(psi))
            return (cn - behind * math.cos(psi) - lateral * math.sin(psi),
                    ce - behind * math.sin(psi) + lateral * math.cos(psi))

        h = 1e-3
        (n1, e1), (n0, e0) = point(h), point(-h)
        speed = math.hypot(n1 - n0, e1 - e0) / (2 * h)
        course = math.atan2(e1 - e0, n1 - n0)  # the formation heading is 0 at t = 0
        ff, v_goal = goal_motion(target, v, omega)
        assert v_goal == pytest.approx(speed, rel=1e-6)
        assert ff == pytest.approx(course, abs=1e-6)
    _, port = _target(9.0, -4.5)
    assert goal_motion(port, v, omega)[1] > v > goal_motion(_target(9.0, 4.5)[1], v, omega)[1]


def test_a_slot_on_the_outside_of_a_turn_is_commanded_faster_and_coasts_faster():
    s, target = _target(9.0, -4.5)  # port: the outside of a turn to starboard
    rate = 1.0 / 60.0
    c = _controller(target, feedforward=True)
    v, psi = c.step(1.0, s.r2, s.r3, 0.0, rate)
    ff, v_goal = goal_motion(target, 0.5, rate)
    assert v == pytest.approx(v_goal, abs=1e-12) and v_goal > 0.55
    assert psi == pytest.approx(ff, abs=1e-12) and psi < 0  # the rear swings out to port
    assert c.coast(2.0, 0.0, rate) == pytest.approx((v_goal, ff), abs=1e-12)
    off = _controller(target)  # feed-forward off: the slot's law without it
    assert off.step(1.0, s.r2, s.r3, 0.0, rate) == pytest.approx((0.5, 0.0), abs=1e-12)


def test_the_papers_triangle_keeps_the_papers_law_bit_for_bit():
    gains = FormationGains(turn_feedforward=True)
    c = FormationController(gains, D)
    c.xi = 0.5
    z2, z3, psi_f, rate = 13.4, 12.1, 0.3, 0.01
    v, psi = c.step(1.0, z2, z3, psi_f, rate)
    eps, delta = 0.5 * (z2 + z3) - D, z3 - z2
    assert v == gains.ksp * eps + 0.5
    xi = 0.5  # dt = 0 on the first step: xi unchanged
    ff = math.atan2(rate * SQRT3_2 * D, xi)
    assert psi == wrap_pi(psi_f + 0.5 * math.pi * max(-1.0, min(1.0, gains.khp * delta)) - ff)
    # a config without a slot gives the law no slot, with one its decoupling
    assert FollowerConfig().slot_target is None
    s = slot_from_offset("fp", 9.0, -4.5, D)
    t = FollowerConfig(sysid=4, followers=(1, 4), slot=(s.r2, s.r3), speed_prior=0.5).slot_target
    assert t.decouple == pytest.approx(decoupling(9.0, -4.5, D))
    assert (t.behind, t.lateral) == (pytest.approx(9.0), pytest.approx(-4.5))
