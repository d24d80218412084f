"""The formation's progress along its planned path (guidance/path_progress.py)."""

from __future__ import annotations

import math

import pytest

from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.guidance.path_progress import PathProgress, PathProgressConfig
from medusa_onboard.guidance.paths import Arc, Line, Path

V_F = 0.5
R = 30.0
# 100 m north, then a clockwise half circle of radius 30 m (heading 0 -> 180 deg), then
# 100 m south: the turn runs over s = 100 .. 100 + 30 pi (188.5 m), at t = 200 .. 388.5 s
PATH = Path([
    Line((0.0, 0.0), (100.0, 0.0)),
    Arc((100.0, R), R, start_angle=-0.5 * math.pi, sweep=math.pi),
    Line((100.0, 2 * R), (0.0, 2 * R)),
])
TURN_START, TURN_END = 100.0, 100.0 + math.pi * R


def progress(**kw) -> PathProgress:
    return PathProgress(PathProgressConfig(**kw), PATH, V_F)


def test_the_path_of_the_tests_turns_clockwise_between_its_legs() -> None:
    assert PATH.heading(50.0) == pytest.approx(0.0)
    assert PATH.heading(TURN_START + 0.5 * math.pi * R) == pytest.approx(0.5 * math.pi)
    assert abs(PATH.heading(TURN_END + 10.0)) == pytest.approx(math.pi)
    assert PATH.curvature(TURN_START + 1.0) == pytest.approx(1.0 / R)


def test_before_any_heading_it_predicts_the_plan_and_is_not_synced() -> None:
    """s = v_f t from mission time 0; heading and turn rate are the path's there."""
    p = progress()
    assert not p.synced
    assert p.s(100.0) == pytest.approx(50.0)
    assert p.heading(100.0) == pytest.approx((0.0, 0.0))
    psi, omega = p.heading(300.0)  # s = 150: on the turn
    assert psi == pytest.approx(PATH.heading(150.0))
    assert omega == pytest.approx(V_F / R)  # clockwise: + (NED)


def test_a_heading_on_a_straight_leg_changes_nothing_but_syncs() -> None:
    p = progress()
    assert p.update(60.0, 0.0)
    assert p.synced and p.s(60.0) == pytest.approx(30.0)


def test_a_heading_on_the_turn_pins_the_progress_down() -> None:
    """The leaders are 10 m behind the plan: at t = 300 s the plan says s = 150, the
    heading says s = 140 (matched from its nearer side: within match_tol, R tol = 0.79 m
    of arc); the correction moves s gain (s* - 150 m)."""
    p = progress(gain=0.8)
    h = PATH.heading(140.0)
    assert p.update(300.0, h)
    s_star = 140.0 + R * p.cfg.match_tol
    assert p.s(300.0) == pytest.approx(150.0 - 0.8 * (150.0 - s_star), abs=0.25)
    assert p.s(310.0) == pytest.approx(p.s(300.0) + 5.0)  # then on at v_f
    p2 = progress(gain=1.0)
    p2.update(300.0, h)
    assert abs(wrap_pi(p2.heading(300.0)[0] - h)) <= p2.cfg.match_tol


def test_the_end_of_a_turn_is_known_without_headings() -> None:
    """Synced in the turn, then no heading for 40 s past its end: the formation heading is
    the next leg's (180 deg) and the turn rate 0, where a rate filter would go on turning."""
    p = progress(gain=1.0)
    t_mid = (TURN_START + 0.5 * math.pi * R) / V_F
    assert p.update(t_mid, PATH.heading(V_F * t_mid))
    t = TURN_END / V_F + 40.0
    psi, omega = p.heading(t)
    assert abs(wrap_pi(psi - math.pi)) < 1e-9 and omega == 0.0


def test_a_straight_heading_when_the_plan_says_turn_pulls_back_to_the_turn_start() -> None:
    """At t = 220 s the plan is 10 m into the turn, but the leaders still head north: the
    nearest matching point is the end of the leg (within the tolerance)."""
    p = progress(gain=1.0)
    assert p.update(220.0, 0.0)
    s_turn_tol = TURN_START + R * p.cfg.match_tol  # the heading is within tol this far in
    assert TURN_START - 0.3 <= p.s(220.0) <= s_turn_tol + 0.3


def test_headings_that_match_nowhere_unsync_it_after_max_mismatches() -> None:
    """East (90 deg) on the first leg: nowhere within 40 m; after three in a row it is not
    synced (the follower falls back to its heading filter), and a match syncs it again."""
    p = progress(max_mismatches=3)
    assert p.update(10.0, 0.0)
    s_before = p.s(30.0)
    for t in (20.0, 30.0):
        assert not p.update(t, 0.5 * math.pi)
        assert p.synced
    assert not p.update(40.0, 0.5 * math.pi)
    assert not p.synced and p.mismatched == 3
    assert p.s(30.0) == pytest.approx(s_before)  # mismatches change nothing
    assert p.update(50.0, 0.0) and p.synced


def test_an_old_heading_is_refused() -> None:
    p = progress()
    assert p.update(50.0, 0.0)
    assert not p.update(40.0, 0.0)
    assert p.matched == 1


def test_progress_stays_on_the_path() -> None:
    p = progress()
    assert p.s(-5.0) == 0.0
    assert p.s(1e6) == pytest.approx(PATH.length)
    assert p.heading(1e6)[1] == 0.0
    with pytest.raises(ValueError):
        PathProgress(PathProgressConfig(), PATH, 0.0)
