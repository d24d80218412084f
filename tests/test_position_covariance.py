"""The follower's position covariance (FormationEstimate.position_covariance) from each
estimator, its rotation into the local frame and its 1-sigma ellipse, and the measured
range names: the trilateration's against a Monte Carlo of its two ranges, the joint's and
the owtt filter's equal to their P[:2, :2].

Formation frame: origin at the leaders' midpoint, x along the formation heading, y to
starboard [m]; leader 2 (port) at (0, -d/2), leader 3 (starboard) at (0, +d/2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from medusa_onboard.acoustics.ranging import RangeMeasurement
from medusa_onboard.estimation.joint import JointConfig, JointInputs, JointRangeFilter
from medusa_onboard.estimation.outlier import OutlierConfig
from medusa_onboard.estimation.owtt import OwttFilterConfig
from medusa_onboard.estimation.range_filter import CVFilterConfig
from medusa_onboard.estimation.start_fit import StartConfig
from medusa_onboard.estimation.trilateration import trilaterate, trilateration_covariance
from medusa_onboard.links.gcs import measured_names
from medusa_onboard.monitor.frame import covariance_to_ned, ellipse_axes
from medusa_onboard.monitor.measured import MeasuredRanges, covariance
from medusa_onboard.roles.estimate import SURFACE
from medusa_onboard.roles.estimate_joint import JointEstimate
from medusa_onboard.roles.estimate_owtt import OwttEstimate
from medusa_onboard.roles.estimate_ranges import RangeFiltersEstimate

D = 13.0
VF = 0.5
STILL = JointInputs(surge=VF, heading=0.0, psi_f=0.0, omega=0.0)


def _ranges(q: tuple[float, float]) -> tuple[float, float]:
    return math.hypot(q[0], q[1] + D / 2), math.hypot(q[0], q[1] - D / 2)


@pytest.mark.parametrize("q", [(-11.26, 0.0), (-8.0, 3.0), (-15.0, -6.0)])
def test_the_trilateration_covariance_matches_a_monte_carlo_of_its_two_ranges(q) -> None:
    """J diag(s2^2, s3^2) J' against the sample covariance of trilaterate's position over
    200 000 noisy range pairs (s2 = 0.1, s3 = 0.15 m: small enough to be linear)."""
    z2, z3 = _ranges(q)
    s2, s3 = 0.1, 0.15
    sxx, sxy, syy = trilateration_covariance(z2, z3, D, s2, s3)
    rng = np.random.default_rng(7)
    n = 200_000
    a = z2 + rng.normal(0, s2, n)
    b = z3 + rng.normal(0, s3, n)
    qy = (a * a - b * b) / (2 * D)
    qx = -np.sqrt(np.maximum(0.0, a * a - (qy + D / 2) ** 2))
    mc = np.cov(np.vstack([qx, qy]))
    np.testing.assert_allclose([sxx, sxy, syy], [mc[0, 0], mc[0, 1], mc[1, 1]],
                               rtol=0.03, atol=2e-4)
    # trilaterate's sigma is the worst axis of that matrix
    lam = np.linalg.eigvalsh(np.array([[sxx, sxy], [sxy, syy]]))[-1]
    assert trilaterate(z2, z3, D, s2, s3)[2] == pytest.approx(math.sqrt(lam), rel=1e-12)


def test_the_trilateration_covariance_is_none_where_the_sigma_is_not_finite() -> None:
    z2, z3 = _ranges((-11.26, 0.0))
    assert trilateration_covariance(z2, z3, D, math.nan, 0.1) is None
    assert trilateration_covariance(D / 2, D / 2, D, 0.1, 0.1) is None  # on the baseline
    assert trilateration_covariance(math.nan, z3, D, 0.1, 0.1) is None
    # slant ranges with a vertical offset: projected first, as trilaterate does
    cov = trilateration_covariance(math.hypot(z2, 3.0), math.hypot(z3, 3.0), D, 0.1, 0.1,
                                   3.0, 3.0, 0.05)
    assert cov is not None and cov[0] > trilateration_covariance(z2, z3, D, 0.1, 0.1)[0]


def test_the_range_filters_covariance_is_their_variances_through_the_jacobian() -> None:
    est = RangeFiltersEstimate(CVFilterConfig(), OutlierConfig(), (2, 3), True, True)
    assert est.position_covariance(0.0, D) is None  # no range yet
    z2, z3 = _ranges((-11.26, 1.0))
    for k in range(12):
        t = 2.0 * k
        for leader, z in ((2, z2), (3, z3)):
            est.fuse(t, RangeMeasurement(leader, z, t, t, 0.0), None, SURFACE)
    t = 23.0
    cov = est.position_covariance(t, D)
    f2, f3 = est.range_filters[2], est.range_filters[3]
    (e2, _), (e3, _) = est.ranges(t)
    assert cov == trilateration_covariance(e2, e3, D, f2.std(t), f3.std(t))
    lam = np.linalg.eigvalsh(np.array([[cov[0], cov[1]], [cov[1], cov[2]]]))[-1]
    assert est.position(t, D)[2] == pytest.approx(math.sqrt(lam), rel=1e-12)


def test_the_joint_covariance_is_its_p() -> None:
    est = JointEstimate(JointConfig(), StartConfig(enabled=False), D, VF, (2, 3))
    assert est.position_covariance(0.0, D) is None
    q = (-11.26, 1.0)
    z2, z3 = _ranges(q)
    for k in range(1, 20):
        t = 1.0 * k
        est.step(t, STILL)
        z = z2 if k % 2 else z3
        est.fuse(t, RangeMeasurement(2 if k % 2 else 3, z + 0.05, t - 0.5, t, 0.0), STILL,
                 SURFACE)
    P = est.joint.covariance()
    assert est.position_covariance(20.0, D) == (P[0, 0], P[0, 1], P[1, 1])
    assert P[0, 1] != 0.0  # a real cross term, not a diagonal


def test_the_joint_filter_covariance_before_its_start() -> None:
    assert JointRangeFilter(JointConfig(), D, VF).position_covariance() is None


def test_the_owtt_covariance_is_its_filters_p() -> None:
    est = OwttEstimate(OwttFilterConfig(), D, VF, (2, 3), None)
    assert est.position_covariance(0.0, D) is None
    est.step(0.0, STILL)
    z2, z3 = _ranges((-11.26, 0.0))
    for k in range(1, 10):
        est.step(float(k), STILL)
        est.fuse(float(k), RangeMeasurement(2 if k % 2 else 3, z2 if k % 2 else z3, k, k, 0.0),
                 STILL, SURFACE)
    P = est.filter.P
    assert est.position_covariance(10.0, D) == (P[0, 0], P[0, 1], P[1, 1])


def test_the_covariance_turns_into_the_local_frame_as_the_position() -> None:
    """A formation heading east (psi = pi/2): the formation's x (along) is east, its y
    (starboard) is south: an ellipse long along the formation is long east-west."""
    nn, ne, ee = covariance_to_ned(math.pi / 2, (4.0, 0.0, 1.0))
    assert (nn, ne, ee) == pytest.approx((1.0, 0.0, 4.0), abs=1e-12)
    a, b, angle = ellipse_axes((nn, ne, ee))
    assert (a, b) == pytest.approx((2.0, 1.0))
    assert abs(abs(angle) - math.pi / 2) < 1e-9  # the major axis east-west
    # a general one: R C R' by matrices, the axes the eigen-decomposition's
    psi, cov = 0.7, (3.0, 1.2, 2.0)
    c, s = math.cos(psi), math.sin(psi)
    R = np.array([[c, -s], [s, c]])
    C = np.array([[cov[0], cov[1]], [cov[1], cov[2]]])
    want = R @ C @ R.T
    got = covariance_to_ned(psi, cov)
    np.testing.assert_allclose(got, [want[0, 0], want[0, 1], want[1, 1]], atol=1e-12)
    lam, vec = np.linalg.eigh(want)
    a, b, angle = ellipse_axes(got, 2.0)
    assert (a, b) == pytest.approx((2 * math.sqrt(lam[1]), 2 * math.sqrt(lam[0])))
    major = np.array([math.cos(angle), math.sin(angle)])
    assert abs(major @ vec[:, 1]) == pytest.approx(1.0)
    assert ellipse_axes((1.0, 2.0, 1.0)) is None  # not positive semi-definite
    assert ellipse_axes((math.nan, 0.0, 1.0)) is None


def test_measured_names_round_trip_and_fit_mavlink() -> None:
    for leader in (0, 2, 3, 255):
        r, t = measured_names.names(leader)
        assert len(r) <= 10 and len(t) <= 10
        assert measured_names.parse(r) == (leader, False)
        assert measured_names.parse(t) == (leader, True)
    for other in ("z2_hat", "zm", "zm_x", "zm_3_u", "zm_300", "zm__t", "pos_sxx"):
        assert measured_names.parse(other) is None
    with pytest.raises(ValueError, match="0..255"):
        measured_names.names(256)


def test_the_ground_keeps_each_leaders_measured_range_its_age_and_period() -> None:
    m = MeasuredRanges()
    assert not m.on_value("q_x", 1.0)
    for name, v in (("zm_2", 13.0), ("zm_2_t", 100.0), ("zm_2_t", 100.0), ("zm_3", 12.0)):
        assert m.on_value(name, v)
    assert [(r.leader, r.range, r.age, r.period) for r in m.ranges(103.0)] == \
        [(2, 13.0, 3.0, None)]  # leader 3's time not heard yet
    m.on_value("zm_3_t", 101.0)
    m.on_value("zm_2", 13.5)
    m.on_value("zm_2_t", 104.0)
    got = {r.leader: r for r in m.ranges(105.0)}
    assert (got[2].range, got[2].age, got[2].period) == (13.5, 1.0, 4.0)
    assert (got[3].age, got[3].period) == (4.0, None)
    assert covariance({"pos_sxx": 1.0, "pos_sxy": 0.1}) is None
    assert covariance({"pos_sxx": 1.0, "pos_sxy": 0.1, "pos_syy": 2.0}) == (1.0, 0.1, 2.0)
