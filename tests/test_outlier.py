import numpy as np

from medusa_onboard.estimation.outlier import OutlierConfig, SlidingWindowOutlierFilter


def test_rejects_multipath_long_ranges_and_keeps_good_ones():
    f = SlidingWindowOutlierFilter(OutlierConfig())
    rng = np.random.default_rng(3)
    bad_ok = good_rejected = 0
    for k in range(500):
        t = 4.0 * k
        true = 13.0 + 2.0 * np.sin(t / 60.0)
        z = true + rng.normal(0, 0.2)
        outlier = k > 5 and k % 17 == 0
        if outlier:
            z += rng.uniform(2.0, 10.0)
        ok = f.check(t, z)
        bad_ok += outlier and ok
        good_rejected += (not outlier) and (not ok)
    assert bad_ok <= 2  # of 29 outliers
    assert good_rejected <= 5  # of ~470 good ranges


def test_a_true_jump_is_accepted_once_it_repeats():
    f = SlidingWindowOutlierFilter(OutlierConfig(window=6))
    for k in range(6):
        assert f.check(4.0 * k, 13.0)
    results = [f.check(24.0 + 4.0 * k, 18.0) for k in range(6)]
    assert not results[0]
    assert results[-1]


def test_accepts_everything_until_min_samples():
    f = SlidingWindowOutlierFilter(OutlierConfig(min_samples=3))
    assert f.check(0.0, 10.0) and f.check(4.0, 50.0) and f.check(8.0, 10.0)
    assert f.accepted == 3
