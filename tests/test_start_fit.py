"""The robust start of the joint estimator (medusa_onboard.estimation.start_fit): ranges of
a follower moving relative to the formation, synthesised from the geometry, fitted."""

from __future__ import annotations

import math

import numpy as np
import pytest

from medusa_onboard.estimation.joint import JointInputs
from medusa_onboard.estimation.start_fit import StartConfig, StartFit

D, V_F = 13.0, 0.5
L = math.sqrt(3.0) / 2.0 * D
ANCHORS = {2: (0.0, -D / 2), 3: (0.0, D / 2)}


def run(q0: tuple[float, float], surge: float, seconds: float = 40.0, sigma: float = 0.2,
        outliers: dict[int, float] | None = None, seed: int = 1,
        cfg: StartConfig | None = None, dz: float = 0.0, dz_told: float | None = None,
        ) -> tuple[StartFit, list[tuple[float, float]]]:
    """A follower at ``q0`` (formation frame) on the formation heading at ``surge`` [m/s]:
    it moves ``surge - v_f`` along x. One range every 2 s, leaders alternating, Gaussian
    noise ``sigma``; ``outliers``: range index -> metres added (multipath); ``dz`` [m] the
    follower's depth below the leaders' transducers (slant ranges), ``dz_told`` the offset
    the fit is given (None: the true one). Returns the fit and the true positions at the
    ranges."""
    rng = np.random.default_rng(seed)
    fit = StartFit(cfg or StartConfig(), D, V_F, (2, 3))
    inputs = JointInputs(surge=surge, heading=0.0, psi_f=0.0, omega=0.0)
    truth = []
    for k, t in enumerate(np.arange(0.0, seconds, 2.0)):
        fit.step(float(t), inputs)
        q = (q0[0] + (surge - V_F) * t, q0[1])
        leader = 2 if k % 2 == 0 else 3
        z = math.hypot(math.dist(q, ANCHORS[leader]), dz) + rng.normal(0.0, sigma)
        z += (outliers or {}).get(k, 0.0)
        fit.add(leader, float(t), z, dz if dz_told is None else dz_told)
        truth.append(q)
    return fit, truth


def test_a_multipath_first_range_is_left_out_and_the_start_is_behind() -> None:
    """The issue's case: the first range 23.1 m against a true 13.4 m."""
    fit, truth = run((-L, 0.0), surge=0.4, outliers={0: 9.7})
    res = fit.result
    assert res is not None and res.consistent
    assert math.dist(res.q, truth[-1]) < 0.6
    assert res.q[0] < 0.0
    assert res.inliers == {2: 9, 3: 10}  # the outlier is out, every true range in


def test_a_start_in_front_at_the_goals_mirror_is_found_in_front() -> None:
    fit, truth = run((L, 0.0), surge=0.4)
    res = fit.result
    assert res is not None and res.consistent
    assert res.q[0] > 0.0 and math.dist(res.q, truth[-1]) < 0.6


def test_without_relative_motion_the_mirror_is_not_excluded() -> None:
    """At the formation's pace both mirrors explain every range: not consistent, though
    located."""
    fit, _ = run((-L, 0.0), surge=V_F)
    res = fit.result
    assert res is not None and res.located and not res.consistent
    assert res.mirror is not None and res.mirror[0] * res.q[0] < 0.0


def test_near_the_baseline_the_two_mirrors_merge() -> None:
    fit, _ = run((0.5, -12.0), surge=V_F)
    res = fit.result
    assert res is not None and res.consistent
    assert res.q == pytest.approx((0.5, -12.0), abs=1.5)  # qx badly conditioned there


def test_too_few_inliers_from_a_leader_is_not_located() -> None:
    """Two of leader 3's first three ranges are multipath: not enough of it to trust."""
    fit, _ = run((-L, 0.0), surge=0.4, seconds=12.0, outliers={1: 5.0, 3: 6.0})
    res = fit.result
    assert res is not None and not res.located and not res.consistent
    assert fit.position(12.0) is None


def test_the_covariance_shrinks_with_ranges_and_position_follows_the_dead_reckoning() -> None:
    short, _ = run((-L, 0.0), surge=0.4, seconds=16.0)
    long, truth = run((-L, 0.0), surge=0.4, seconds=40.0)
    assert np.trace(long.result.cov) < np.trace(short.result.cov)
    # 10 s after the last range, on the dead reckoning (x falls back at 0.1 m/s)
    q = long.position(48.0)
    assert q == pytest.approx((truth[-1][0] - 0.1 * 10.0, truth[-1][1]), abs=0.6)


def test_ranges_before_the_dead_reckoning_starts_are_refused() -> None:
    fit = StartFit(StartConfig(), D, V_F, (2, 3))
    with pytest.raises(ValueError, match="step"):
        fit.add(2, 0.0, 13.0)
    fit.step(0.0, JointInputs(0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="leader 4"):
        fit.add(4, 0.0, 13.0)
    assert fit.add(2, 0.0, 13.0) is None  # one leader only: no fit yet


def test_at_10_m_depth_the_start_converges_behind() -> None:
    """Slant ranges of a follower 10 m below the leaders' transducers, the issue's
    multipath first range too: the fit on slant ranges with the depth offset is
    consistent, behind, as close as at the surface; told dz = 0, the same ranges put it
    metres off (the slant ranges read as horizontal ones)."""
    fit, truth = run((-L, 0.0), surge=0.4, outliers={0: 9.7}, dz=10.0)
    res = fit.result
    assert res is not None and res.consistent and res.q[0] < 0.0
    assert math.dist(res.q, truth[-1]) < 0.6
    assert res.inliers == {2: 9, 3: 10}
    flat, truth = run((-L, 0.0), surge=0.4, outliers={0: 9.7}, dz=10.0, dz_told=0.0)
    assert flat.result is not None and math.dist(flat.result.q, truth[-1]) > 3.0


def test_under_water_the_nearest_distance_is_horizontal_and_the_covariance_honest() -> None:
    """nearest() bounds the *horizontal* distance (the start motion compares it with d);
    near the vertical the slant ranges hold less horizontal information, and the fit's
    covariance says so (larger than the same motion's at the surface)."""
    fit, truth = run((-L, 0.0), surge=0.4, dz=10.0, sigma=0.0)
    near = fit.nearest(38.0)  # the ranges at 30-38 s, leaders alternating from 2
    want = min(math.dist(q, ANCHORS[2 if k % 2 == 0 else 3])
               for k, q in enumerate(truth) if 2.0 * k >= 30.0)
    assert near == pytest.approx(want, abs=1e-9)
    surface, _ = run((-3.0, -6.0), surge=V_F, sigma=0.2, seconds=40.0)
    deep, _ = run((-3.0, -6.0), surge=V_F, sigma=0.2, seconds=40.0, dz=10.0)
    assert np.trace(deep.result.cov) > 2.0 * np.trace(surface.result.cov)
