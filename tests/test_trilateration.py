"""The follower's position and sigma from two filtered ranges (estimation.trilateration)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from medusa_onboard.estimation.trilateration import trilaterate

D = 13.0


def test_at_the_goal_it_is_behind_the_midpoint() -> None:
    qx, qy, sd = trilaterate(D, D, D, 0.3, 0.3)
    assert (qx, qy) == pytest.approx((-math.sqrt(3) / 2 * D, 0.0))
    assert 0.3 < sd < 0.5


def test_the_sigma_is_the_spread_of_the_position_under_range_noise() -> None:
    """Monte Carlo of the ranges with sigmas 0.3 and 0.5 m against the linearised sigma."""
    rng = np.random.default_rng(3)
    z2, z3 = 15.0, 12.0
    qx, qy, sd = trilaterate(z2, z3, D, 0.3, 0.5)
    pts = np.array([trilaterate(z2 + rng.normal(0, 0.3), z3 + rng.normal(0, 0.5), D)[:2]
                    for _ in range(4000)])
    worst = math.sqrt(max(np.linalg.eigvalsh(np.cov(pts.T))))
    assert sd == pytest.approx(worst, rel=0.1)
    assert np.mean(pts, axis=0) == pytest.approx((qx, qy), abs=0.05)


def test_unknown_ranges_and_sigmas() -> None:
    assert trilaterate(math.nan, 13.0, D) is None
    assert math.isnan(trilaterate(13.0, 13.0, D)[2])  # no sigmas: no figure
    assert trilaterate(6.5, 6.5, D, 0.2, 0.2)[2] == math.inf  # on the baseline


def test_slant_ranges_with_their_depth_offsets_give_the_horizontal_position() -> None:
    """10 m below the leaders' transducers, at the goal: the slant ranges sqrt(d^2 + dz^2)
    with dz give the goal, with a sigma larger than the surface's by about r / h (1.26);
    without dz they put the follower 3.8 m too far behind."""
    r = math.hypot(D, 10.0)
    qx, qy, sd = trilaterate(r, r, D, 0.3, 0.3, dz2=10.0, dz3=10.0, s_dz=0.05)
    assert (qx, qy) == pytest.approx((-math.sqrt(3) / 2 * D, 0.0))
    surface = trilaterate(D, D, D, 0.3, 0.3)[2]
    assert sd == pytest.approx(surface * r / D, rel=0.02)
    flat = trilaterate(r, r, D, 0.3, 0.3)
    assert flat[0] == pytest.approx(-math.sqrt(r * r - D * D / 4)) and flat[0] < qx - 3.5
    assert trilaterate(r, r, D, dz2=math.nan) is None
