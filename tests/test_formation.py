"""Formation law and the frame check asked for in REFERENCE.md section 1."""

import math

import pytest

from medusa_onboard.control.formation import (
    FormationController,
    FormationGains,
    formation_errors,
    heading_offset,
)
from medusa_onboard.estimation.heading_estimator import interior_angles, range_only_heading

D = 13.0


def goal_geometry(psi_f: float, d: float = D):
    """Leaders at +-d/2 abreast (2 to port, 3 to starboard), follower at its goal, NED."""
    c, s = math.cos(psi_f), math.sin(psi_f)
    # port = heading - 90 deg in NED (clockwise angles)
    p2 = (-s * (-d / 2), c * (-d / 2))
    p3 = (-s * (d / 2), c * (d / 2))
    back = -math.sqrt(3) / 2 * d
    x = (c * back, s * back)
    return x, p2, p3


def bearing(a, b):
    return math.atan2(b[1] - a[1], b[0] - a[0])


@pytest.mark.parametrize("psi_f", [0.0, 0.7, -2.0, math.pi - 0.1])
def test_frame_matches_the_papers_alpha_formulas(psi_f):
    x, p2, p3 = goal_geometry(psi_f)
    z2, z3 = math.dist(x, p2), math.dist(x, p3)
    th2, th3 = interior_angles(z2, z3, D)
    alpha2 = th2 + psi_f - math.pi / 2
    alpha3 = -th3 + psi_f + math.pi / 2
    assert math.remainder(bearing(x, p2) - alpha2, 2 * math.pi) == pytest.approx(0, abs=1e-9)
    assert math.remainder(bearing(x, p3) - alpha3, 2 * math.pi) == pytest.approx(0, abs=1e-9)
    # at the goal both interior angles are 60 deg and leader 2 is 30 deg to port
    assert th2 == pytest.approx(math.pi / 3) and th3 == pytest.approx(math.pi / 3)
    e = formation_errors(z2, z3, D)
    assert e.eps == pytest.approx(0.0, abs=1e-9) and e.delta == pytest.approx(0.0, abs=1e-9)


def test_heading_law_turns_toward_the_farther_leader():
    # follower displaced to port: closer to leader 2, delta = z3 - z2 > 0 -> turn starboard
    x, p2, p3 = goal_geometry(0.0)
    x = (x[0], x[1] - 2.0)  # 2 m west = to port when heading north
    z2, z3 = math.dist(x, p2), math.dist(x, p3)
    c = FormationController(FormationGains(), D)
    _, psi = c.step(0.0, z2, z3, 0.0)
    assert c.delta > 0 and psi > 0  # clockwise = starboard in NED


def test_gamma_is_pi_over_2_sat():
    assert heading_offset(0.25, 100.0) == pytest.approx(math.pi / 2)
    assert heading_offset(0.25, -100.0) == pytest.approx(-math.pi / 2)
    assert heading_offset(0.25, 2.0) == pytest.approx(math.pi / 2 * 0.5)


def test_pi_speed_law_integrates_eps_and_respects_limits():
    g = FormationGains(ksp=0.1, ki=0.01, v_max=1.0)
    c = FormationController(g, D)
    v, _ = c.step(0.0, D + 1.0, D + 1.0, 0.0)
    assert v == pytest.approx(0.1)
    for k in range(1, 11):
        v, _ = c.step(float(k), D + 1.0, D + 1.0, 0.0)
    assert c.xi == pytest.approx(0.1, rel=1e-9)  # 10 s * Ki * eps
    assert v == pytest.approx(0.1 + 0.09)  # P term + integral before this step's increment
    # huge error: saturates at v_max and the integrator does not wind up past it
    for k in range(11, 2000):
        v, _ = c.step(float(k), D + 50.0, D + 50.0, 0.0)
    assert v == pytest.approx(1.0) and c.xi <= 1.0
    # negative error never commands reverse
    v, _ = c.step(2000.0, D - 50.0, D - 50.0, 0.0)
    assert v == 0.0


def test_gains_outside_the_stability_bound_are_refused():
    with pytest.raises(ValueError, match="sqrt"):
        FormationGains(ksp=0.1, ki=0.05)


@pytest.mark.parametrize("psi_f", [0.3, -1.2, 2.5])
def test_range_only_heading_recovers_psi_f_from_exact_rates(psi_f):
    """Follower off the goal, with exact range rates from the kinematics (paper II-A)."""
    v_f, v, psi = 0.5, 0.6, psi_f + 0.2
    x, p2, p3 = goal_geometry(psi_f)
    x = (x[0] + 1.5, x[1] - 0.8)

    def zdot(p):
        dn, de = p[0] - x[0], p[1] - x[1]
        z = math.hypot(dn, de)
        vl = (v_f * math.cos(psi_f), v_f * math.sin(psi_f))
        vx = (v * math.cos(psi), v * math.sin(psi))
        return (dn * (vl[0] - vx[0]) + de * (vl[1] - vx[1])) / z

    z2, z3 = math.dist(x, p2), math.dist(x, p3)
    est = range_only_heading(z2, z3, zdot(p2), zdot(p3), D, v, psi, xi=v_f)
    assert math.remainder(est - psi_f, 2 * math.pi) == pytest.approx(0.0, abs=1e-6)
    assert range_only_heading(z2, z3, 0.0, 0.0, D, 0.0, psi, xi=v_f) is None
