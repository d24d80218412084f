"""The follower's motion before its position is known (estimation.start_motion): safe on
both mirrors, and the motion that tells them apart."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from medusa_onboard.estimation.start_fit import StartConfig
from medusa_onboard.estimation.start_motion import lane, start_velocity, to_command

D = 13.0
L = math.sqrt(3.0) / 2.0 * D
CFG = StartConfig()


def closing_speed(q: tuple[float, float], v: tuple[float, float], p: tuple[float, float]) -> float:
    """d/dt of the distance from q to p under the relative velocity v [m/s]."""
    dx, dy = q[0] - p[0], q[1] - p[1]
    return (dx * v[0] + dy * v[1]) / math.hypot(dx, dy)


@settings(max_examples=400, deadline=None)
@given(st.floats(0.0, 30.0), st.floats(-25.0, 25.0), st.sampled_from([13.0, 7.0, 30.0]))
def test_close_to_a_leader_it_never_closes_in_on_it_on_either_mirror(
        ax: float, qy: float, d: float) -> None:
    """Before the side is known the command depends on |qx| and qy only; within clearance
    of a leader it moves away from it (or keeps its distance) whichever mirror is true."""
    v = start_velocity((ax, qy), False, d, CFG)
    assert v == start_velocity((-ax, qy), False, d, CFG)
    for qx in (ax, -ax):
        for p in ((0.0, -d / 2), (0.0, d / 2)):
            if 1e-6 < math.dist((qx, qy), p) < CFG.clearance:
                assert closing_speed((qx, qy), v, p) >= -1e-9


def test_it_moves_one_way_until_the_side_is_known_then_towards_the_goal() -> None:
    # no fit yet: forwards while the nearest range says the goal is still ahead
    assert start_velocity(None, False, D, CFG, nearest=20.0)[0] == pytest.approx(
        min(CFG.forward_speed, CFG.along_gain * 7.0))
    assert start_velocity(None, False, D, CFG, nearest=13.5) == (0.0, 0.0)  # at the goal's
    assert start_velocity(None, False, D, CFG, nearest=9.0) == (-CFG.min_speed, 0.0)
    assert start_velocity(None, False, D, CFG, nearest=5.0) == (0.0, 0.0)  # close: no x
    assert start_velocity(None, False, D, CFG) == (0.0, 0.0)
    # a fit, side unknown: the same steady fall-back on both mirrors, wherever it is
    for ax in (L + 2.9, L, 6.0):
        assert start_velocity((-ax, 0.0), False, D, CFG)[0] == pytest.approx(-CFG.min_speed)
    # ... up to max_fallback beyond the goal's distance; from farther, forwards to there
    assert start_velocity((-L - 8.0, 0.0), False, D, CFG)[0] == pytest.approx(
        min(CFG.forward_speed, CFG.along_gain * (8.0 - CFG.max_fallback)))
    # side known: towards qx = -L, at most forward_speed / back_speed
    assert start_velocity((-30.0, 0.0), True, D, CFG)[0] == pytest.approx(CFG.forward_speed)
    assert start_velocity((L, 0.0), True, D, CFG)[0] == pytest.approx(-CFG.back_speed)
    assert start_velocity((-L, 0.0), True, D, CFG)[0] == pytest.approx(0.0, abs=1e-12)


def test_out_of_its_lane_in_front_of_a_leader_it_only_moves_sideways() -> None:
    vx, vy = start_velocity((2.0, -8.0), True, D, CFG)  # 2 m ahead, 1.5 m outboard of 2
    assert vx == 0.0 and vy < 0.0  # outwards, to the outside lane
    assert lane(-8.0, D, CFG) == (-(D / 2 + CFG.clearance + 1.0), 1.0)
    assert lane(3.0, D, CFG) == (0.0, D / 2 - CFG.clearance)
    assert lane(3.0, 7.0, CFG)[0] == pytest.approx(7.0 / 2 + CFG.clearance + 1.0)  # narrow
    # between leaders 7 m apart, 3 m ahead: no lane between them, no crossing this close
    assert start_velocity((3.0, 1.0), False, 7.0, CFG) == (0.0, 0.0)


def test_the_command_is_the_formations_velocity_plus_the_relative_one() -> None:
    speed, heading = to_command((0.0, 0.0), 1.0, 0.5)
    assert (speed, heading) == pytest.approx((0.5, 1.0))
    speed, heading = to_command((-0.5, 0.5), 0.0, 0.5)  # pure starboard at 0.5 m/s
    assert (speed, heading) == pytest.approx((0.5, math.pi / 2))
