"""OWTT estimator: what one-way pseudo-ranges tell, and what a two-way exchange adds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from medusa_onboard.estimation.owtt import OwttFilter, OwttFilterConfig

D = 13.0
C = 1500.0
L = math.sqrt(3) / 2 * D
P2, P3 = np.array([0.0, -D / 2]), np.array([0.0, D / 2])


def _true_ranges(q):
    return float(np.linalg.norm(q - P2)), float(np.linalg.norm(q - P3))


def _modes(r2, r3):
    return 0.5 * (r2 + r3), r3 - r2


def _run(cfg, q_true, offset, drift, duration, two_way_every=0, seed=3, q0=(-L, 0.0)):
    rng = np.random.default_rng(seed)
    f = OwttFilter(cfg, D, q0, 0.0)
    for step in range(1, duration + 1):
        t = float(step)
        r = _true_ranges(q_true)
        i = step % 2
        f.update_one_way((2, 3)[i], t, r[i] + C * (offset + drift * t) + rng.normal(0, 0.28))
        if two_way_every and step % two_way_every == 0:
            for j in (0, 1):
                f.update_two_way((2, 3)[j], t, r[j] + rng.normal(0, 0.2))
    return f


def test_differential_mode_is_clock_free_the_common_mode_is_not():
    q_true = np.array([-L + 1.0, 1.5])
    # a clock 10 ms off (15 m of pseudo-range), the prior allowing it
    cfg = OwttFilterConfig(offset_sigma0=0.02, q_pos=0.0)
    f = _run(cfg, q_true, offset=0.01, drift=0.0, duration=600)
    eps_t, delta_t = _modes(*_true_ranges(q_true))
    eps_e, delta_e = _modes(*f.ranges())
    assert abs(delta_e - delta_t) < 0.1  # rho3 - rho2 = r3 - r2
    assert abs(eps_e - eps_t) > 1.0  # the common mode and c * offset trade off
    # ... but their sum is what the pseudo-ranges measure
    assert eps_e + C * f.offset == pytest.approx(eps_t + C * 0.01, abs=0.1)


def test_two_way_exchanges_calibrate_the_offset_and_the_drift():
    q_true = np.array([-L + 1.0, 1.5])
    cfg = OwttFilterConfig(offset_sigma0=0.02, drift_ppm=10.0, q_pos=0.0)
    f = _run(cfg, q_true, offset=0.01, drift=10e-6, duration=1800, two_way_every=60)
    eps_t, delta_t = _modes(*_true_ranges(q_true))
    eps_e, delta_e = _modes(*f.ranges())
    assert abs(eps_e - eps_t) < 0.1 and abs(delta_e - delta_t) < 0.1
    assert f.offset == pytest.approx(0.01 + 10e-6 * 1800, abs=5e-5)  # 7.5 cm
    assert f.drift == pytest.approx(10e-6, abs=0.5e-6)


def test_a_good_clock_needs_no_exchange():
    q_true = np.array([-L - 0.7, -1.0])
    cfg = OwttFilterConfig(drift_ppm=1e-4, q_pos=0.0)  # clock set at the surface
    f = _run(cfg, q_true, offset=0.0, drift=1e-10, duration=600)
    assert f.position == pytest.approx(tuple(q_true), abs=0.15)


def test_two_way_ranges_leave_the_clock_alone():
    f = OwttFilter(OwttFilterConfig(), D, (-L, 0.0), 0.0)
    clock_p = f.P[2:, 2:].copy()
    for k in range(1, 21):
        f.update_two_way((2, 3)[k % 2], float(k), D + 0.5)
    assert f.x[2] == 0.0 and f.x[3] == 0.0
    f2 = OwttFilter(OwttFilterConfig(), D, (-L, 0.0), 0.0)
    f2.predict(20.0)  # the same propagation, no measurement
    np.testing.assert_allclose(f.P[2:, 2:], f2.P[2:, 2:])
    assert not np.allclose(f.P[2:, 2:], clock_p)  # the clock's uncertainty grows
    r2, r3 = f.ranges()
    assert r2 == pytest.approx(D + 0.5, abs=0.1) and r3 == pytest.approx(D + 0.5, abs=0.1)


def test_slant_pseudo_range_with_a_known_depth_offset():
    q_true = np.array([-L, 0.0])
    dz = 8.0
    f = OwttFilter(OwttFilterConfig(q_pos=0.0), D, (-L + 2.0, 1.0), 0.0)
    for k in range(1, 200):
        i = k % 2
        h = _true_ranges(q_true)[i]
        f.update_one_way((2, 3)[i], float(k), math.hypot(h, dz), dz=dz)
    assert f.position == pytest.approx((-L, 0.0), abs=0.05)


def test_gate_rejects_a_wild_pseudo_range_and_counts_it():
    f = _run(OwttFilterConfig(), np.array([-L, 0.0]), 0.0, 0.0, 100)
    f.predict(101.0)
    x = f.x.copy()
    assert not f.update_one_way(2, 101.0, D + 40.0)
    assert f.rejected == 1
    np.testing.assert_allclose(f.x, x)
    assert f.update_one_way(2, 102.0, D)


def test_bad_calls_are_refused():
    f = OwttFilter(OwttFilterConfig(), D, (-L, 0.0), 10.0)
    with pytest.raises(ValueError, match="before the filter's time"):
        f.predict(9.0)
    with pytest.raises(ValueError, match="leader 5 is not one of"):
        f.update_one_way(5, 11.0, 13.0)
    with pytest.raises(ValueError, match="two distinct ids"):
        OwttFilter(OwttFilterConfig(), D, (-L, 0.0), 0.0, leaders=(2, 2))
    with pytest.raises(ValueError):
        OwttFilterConfig(drift_ppm=0.0)


def _nees_run(seed, ppm, two_way_every, duration=300, q0_sigma=0.0):
    rng = np.random.default_rng(seed)
    q = np.array([-L, 0.0])
    drift = ppm * 1e-6 * rng.choice((-1.0, 1.0))
    q0 = (q[0] + rng.normal(0, q0_sigma), q[1] + rng.normal(0, q0_sigma))
    f = OwttFilter(OwttFilterConfig(drift_ppm=ppm), D, q0, 0.0)
    for k in range(1, duration + 1):
        t = float(k)
        q = q + rng.normal(0, 0.05, 2)  # the filter's own-motion noise, 0.0025 m^2/s
        r = _true_ranges(q)
        f.update_one_way((2, 3)[k % 2], t, r[k % 2] + C * drift * t + rng.normal(0, 0.28))
        if two_way_every and k % two_way_every == 0:
            for j in (0, 1):
                f.update_two_way((2, 3)[j], t, r[j] + rng.normal(0, 0.2))
    e = np.array(f.position) - q
    return float(e @ np.linalg.solve(f.P[:2, :2], e)), f


def test_covariance_is_consistent_with_its_errors():
    # NEES of the position, 2 degrees of freedom: a consistent filter averages 2
    for ppm, every in ((10.0, 20), (1e-4, 0)):
        nees = [_nees_run(seed, ppm, every)[0] for seed in range(20)]
        assert 1.0 < float(np.mean(nees)) < 3.5, (ppm, np.mean(nees))


def test_a_filter_started_beside_the_leader_reacquires():
    # started 13 m off, beside the port leader: the first update jumps, the gate then locks
    # out the starboard leader's ranges; after 10 in a row the position listens again
    nees, f = _nees_run(6, 10.0, 20, duration=600, q0_sigma=5.0)
    assert f.reacquisitions >= 1
    assert nees < 13.8  # chi2(2) at 0.999
