"""Slots in the formation frame: conversions, formation errors, bounds."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from medusa_onboard.control.formation import formation_errors
from medusa_onboard.guidance.slots import (
    SlotBounds,
    SlotSpec,
    check_slots,
    errors_at,
    gdop,
    offset_of,
    paper_slot,
    ranges_at,
    sight_angle_deg,
    slot_errors,
    slot_from_offset,
    slot_from_ranges,
    slot_problems,
)

D = 13.0
L_PAPER = math.sqrt(3) / 2 * D


def test_paper_slot_is_the_triangle_behind_the_midpoint():
    s = paper_slot(D)
    x, y = s.position
    assert x == pytest.approx(-math.sqrt(3) / 2 * D)
    assert y == pytest.approx(0.0, abs=1e-12)
    assert sight_angle_deg(x, y, D) == pytest.approx(60.0)
    assert gdop(x, y, D) == pytest.approx(math.sqrt(2) / math.sin(math.radians(60)))
    s2 = slot_from_offset("o", math.sqrt(3) / 2 * D, 0.0, D)
    assert (s2.r2, s2.r3) == (pytest.approx(D), pytest.approx(D))


@given(st.floats(-30, 30), st.floats(-30, 30))
def test_paper_slot_errors_are_the_formation_laws_bit_for_bit(z2, z3):
    z2, z3 = abs(z2) + 0.1, abs(z3) + 0.1
    a = slot_errors(z2, z3, paper_slot(D))
    b = formation_errors(z2, z3, D)
    assert (a.eps, a.delta) == (b.eps, b.delta)


@given(st.floats(0.5, 40.0), st.floats(-25.0, 25.0))
def test_offset_and_ranges_round_trip(behind, lateral):
    s = slot_from_offset("s", behind, lateral, D)
    b, lat = offset_of(s)
    assert b == pytest.approx(behind, abs=1e-6)
    assert lat == pytest.approx(lateral, abs=1e-6)
    again = slot_from_ranges("t", s.r2, s.r3, D)
    assert again.position == pytest.approx(s.position, abs=1e-9)


def test_starboard_slot_has_the_longer_port_range_and_zero_errors_on_it():
    s = slot_from_offset("stbd", 12.0, 6.0, D)
    assert s.r2 > s.r3
    e = errors_at(*s.position, s)
    assert e.eps == pytest.approx(0.0, abs=1e-12)
    assert e.delta == pytest.approx(0.0, abs=1e-12)
    # one metre further behind: both ranges grow, eps > 0 (the follower must speed up)
    x, y = s.position
    assert errors_at(x - 1.0, y, s).eps > 0.5
    # one metre to port: leader 3 is farther than the slot wants, delta > 0 (the heading
    # law turns to starboard, back to the slot)
    assert errors_at(x, y - 1.0, s).delta > 0.5


def test_ranges_that_close_no_triangle_are_refused_with_the_slot_named():
    with pytest.raises(ValueError, match="slot 'bad'.*triangle"):
        slot_from_ranges("bad", 3.0, 20.0, D)
    with pytest.raises(ValueError, match="slot 'ahead'.*behind"):
        slot_from_offset("ahead", -2.0, 0.0, D)


def test_slot_near_the_baseline_is_refused_with_the_angle_bound():
    near = slot_from_offset("near", 1.0, 0.0, D)  # 1 m behind the midpoint: 162 deg
    probs = slot_problems([near], SlotBounds())
    assert any("'near'" in p and "[30, 150] deg" in p for p in probs), probs
    outboard = slot_from_offset("outboard", 3.0, 14.0, D)  # beside leader 3, on its line
    assert any("'outboard'" in p and "deg apart" in p for p in slot_problems(
        [outboard], SlotBounds(min_separation=1.0)))
    far = slot_from_offset("far", 30.0, 0.0, D)  # 24.2 deg
    assert any("'far'" in p for p in slot_problems([far], SlotBounds()))
    ok = slot_from_offset("ok", 20.0, 0.0, D)  # 36 deg
    assert slot_problems([ok], SlotBounds()) == []


def test_angle_bound_edges_on_the_centre_line_at_d13():
    lo = (D / 2) / math.tan(math.radians(75))  # 150 deg
    hi = (D / 2) / math.tan(math.radians(15))  # 30 deg
    assert lo == pytest.approx(1.742, abs=1e-3) and hi == pytest.approx(24.26, abs=1e-2)
    b = SlotBounds(min_separation=1.0)
    assert slot_problems([slot_from_offset("a", lo + 0.01, 0.0, D)], b) == []
    assert slot_problems([slot_from_offset("a", lo - 0.01, 0.0, D)], b) != []
    assert slot_problems([slot_from_offset("a", hi - 0.01, 0.0, D)], b) == []
    assert slot_problems([slot_from_offset("a", hi + 0.01, 0.0, D)], b) != []


def test_slot_within_min_separation_of_a_leader_is_refused():
    s = slot_from_offset("close", 3.0, -6.5, D)  # 3 m behind leader 2
    probs = slot_problems([s], SlotBounds(min_separation=4.0, min_sight_angle_deg=10.0))
    assert any("3.00 m from leader 2" in p and "min_separation = 4 m" in p for p in probs)
    assert not any("leader 3" in p for p in probs)


def test_slots_too_close_together_are_refused_with_the_bound():
    a = paper_slot(D, "f1")
    x, y = a.position
    b = slot_from_offset("f2", -x + 6.0, y, D)  # 6 m further behind
    bounds = SlotBounds(estimator_error=1.5, safety_distance=4.0)
    probs = slot_problems([a, b], bounds)
    assert probs == ["slots 'f1' and 'f2': 6.00 m apart, under 2 x estimator_error + "
                     "safety_distance = 7 m"]
    c = slot_from_offset("f3", -x + 7.5, y, D)
    assert slot_problems([a, c], bounds) == []
    with pytest.raises(ValueError, match="'f1' and 'f2'"):
        check_slots([a, b], bounds)
    check_slots([a, c], bounds)


def test_four_followers_in_two_ranks_are_accepted():
    slots = [slot_from_offset(f"f{i}", behind, lat, D) for i, (behind, lat) in enumerate(
        [(11.26, -4.0), (11.26, 4.0), (19.0, -4.0), (19.0, 4.0)])]
    assert slot_problems(slots, SlotBounds()) == []
    for s in slots:
        z2, z3 = ranges_at(*s.position, D)
        assert (z2, z3) == (pytest.approx(s.r2), pytest.approx(s.r3))


def test_bounds_are_validated():
    with pytest.raises(ValueError):
        SlotBounds(min_sight_angle_deg=95)
    with pytest.raises(ValueError):
        SlotBounds(min_separation=0)


def test_sight_angle_is_the_angle_between_the_lines_of_sight_anywhere():
    assert sight_angle_deg(-L_PAPER, 0.0, D) == pytest.approx(60.0)
    assert sight_angle_deg(L_PAPER, 0.0, D) == pytest.approx(60.0)  # the mirror in front
    assert sight_angle_deg(0.0, 0.0, D) == pytest.approx(180.0)
    assert sight_angle_deg(0.0, 10.0, D) == pytest.approx(0.0, abs=1e-9)


def test_slot_spec_from_a_mission_takes_ranges_or_offset():
    a = SlotSpec(name="f1", ranges=(D, D)).to_slot(D)
    b = SlotSpec(name="f2", offset=(L_PAPER, 0.0)).to_slot(D)
    assert a.position == pytest.approx(b.position)
    with pytest.raises(ValueError, match="slot 'f3': give exactly one of ranges, offset"):
        SlotSpec(name="f3", ranges=(D, D), offset=(5.0, 0.0))
    with pytest.raises(ValueError, match="exactly one"):
        SlotSpec(name="f4")
    with pytest.raises(ValueError, match="slot 'f5'.*triangle"):
        SlotSpec(name="f5", ranges=(1.0, 30.0)).to_slot(D)
