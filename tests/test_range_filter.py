import math

import numpy as np
import pytest

from medusa_onboard.estimation.range_filter import (
    CVFilterConfig,
    HybridCVFilter,
    cv_process_noise,
)


def test_tracks_a_linearly_changing_range_and_its_rate():
    f = HybridCVFilter(CVFilterConfig(measurement_sigma=0.2, process_noise=0.01))
    rng = np.random.default_rng(0)
    for k in range(60):
        t = 4.0 * k
        f.update(t, 20.0 + 0.1 * t + rng.normal(0, 0.2))
    z, rate = f.estimate(240.0)
    assert z == pytest.approx(20.0 + 24.0, abs=0.3)
    assert rate == pytest.approx(0.1, abs=0.02)


def test_estimate_is_a_continuous_prediction_between_updates():
    f = HybridCVFilter(CVFilterConfig())
    f.update(0.0, 10.0)
    f.update(4.0, 12.0)
    z4, r = f.estimate(4.0)
    z6, _ = f.estimate(6.0)
    assert z6 == pytest.approx(z4 + 2.0 * r)
    # asking does not change the state
    assert f.estimate(4.0)[0] == z4


def test_before_first_update_is_nan_and_older_measurements_are_refused():
    f = HybridCVFilter(CVFilterConfig())
    assert math.isnan(f.estimate(1.0)[0])
    f.update(5.0, 3.0)
    with pytest.raises(ValueError):
        f.update(4.0, 3.0)


def test_angular_filter_wraps_innovation_across_north():
    f = HybridCVFilter(CVFilterConfig(measurement_sigma=0.05, process_noise=1e-4), angular=True)
    # heading hovering around north: +-179 deg must average to 180, not 0
    for k in range(20):
        f.update(2.0 * k, math.radians(179.0 if k % 2 else -179.0))
    psi, _ = f.estimate(40.0)
    assert abs(abs(psi) - math.pi) < math.radians(2.0)


def test_angular_filter_follows_a_steady_turn_through_the_wrap():
    f = HybridCVFilter(CVFilterConfig(measurement_sigma=0.02, process_noise=1e-4), angular=True)
    rate = math.radians(1.0)  # deg/s
    for k in range(200):
        t = 2.0 * k
        f.update(t, math.remainder(rate * t, 2 * math.pi))
    psi, r = f.estimate(400.0)
    assert math.remainder(psi - rate * 400.0, 2 * math.pi) == pytest.approx(0.0, abs=0.01)
    assert r == pytest.approx(rate, rel=0.05)


def test_std_grows_between_updates():
    f = HybridCVFilter(CVFilterConfig())
    f.update(0.0, 1.0)
    f.update(4.0, 1.0)
    assert f.std(8.0) > f.std(4.0)


def test_a_measurement_sigma_per_update_weighs_it_and_the_default_is_unchanged():
    """The follower under water passes each projected range's sigma (amplified by r / h):
    a second measurement with sigma 3 moves the estimate by P / (P + 9) of its innovation
    (P the predicted variance, by hand); passing measurement_sigma itself gives the default's
    numbers exactly."""
    cfg = CVFilterConfig(measurement_sigma=0.3, process_noise=0.02, initial_rate_sigma=0.5)
    plain, same, wide = (HybridCVFilter(cfg) for _ in range(3))
    for f, s in ((plain, None), (same, 0.3), (wide, 3.0)):
        f.update(0.0, 10.0, s)
        f.update(2.0, 11.0, s)
    assert plain.estimate(2.0) == same.estimate(2.0) and plain.std(5.0) == same.std(5.0)
    # the first update's variance is sigma^2: predicted over 2 s, then the gain
    p = 9.0 + 4.0 * 0.25 + 0.02 * 8.0 / 3.0
    assert wide.estimate(2.0)[0] == pytest.approx(10.0 + p / (p + 9.0) * 1.0)
    with pytest.raises(ValueError, match="sigma"):
        wide.update(4.0, 11.0, math.nan)


def test_cv_process_noise_is_filterpys_bit_for_bit():
    # the filter builds Q itself (cheaper): the numbers must stay filterpy's exactly
    from filterpy.common import Q_continuous_white_noise

    rng = np.random.default_rng(3)
    for dt, q in [(4.0, 0.02), (0.1, 1e-4), (1e-9, 7.0), *rng.uniform(0.0, 9.0, (200, 2))]:
        ours = cv_process_noise(float(dt), float(q))
        ref = Q_continuous_white_noise(dim=2, dt=float(dt), spectral_density=float(q))
        assert ours.dtype == ref.dtype and ours.shape == ref.shape == (2, 2)
        assert ours.tobytes() == ref.tobytes()
