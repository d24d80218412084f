"""The paper's estimator: per leader a sliding-window outlier filter and a hybrid range
filter (II-C), behind :class:`~medusa_onboard.roles.estimate.FormationEstimate`.

Slant ranges (``depth.slant_projection``, on by default, a switch: off is the paper,
which flew on the surface): each range is projected to the horizontal,
``h = sqrt(r^2 - dz^2)`` (:func:`~medusa_onboard.estimation.slant.horizontal`), before the
outlier filter and the range filter, so that both work on the horizontal distances the
formation is defined in, each with its amplified noise as the range filter's measurement
sigma (:func:`~medusa_onboard.estimation.slant.horizontal_sigma`). With ``dz = 0`` the
range goes through untouched.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from medusa_onboard.acoustics.ranging import RangeMeasurement
from medusa_onboard.estimation.joint import JointInputs
from medusa_onboard.estimation.outlier import OutlierConfig, SlidingWindowOutlierFilter
from medusa_onboard.estimation.range_filter import CVFilterConfig, HybridCVFilter
from medusa_onboard.estimation.slant import horizontal, horizontal_sigma
from medusa_onboard.estimation.trilateration import trilaterate, trilateration_covariance
from medusa_onboard.roles.estimate import FormationEstimate, Fused, Vertical

if TYPE_CHECKING:
    from medusa_onboard.roles.follower_config import FollowerConfig


class RangeFiltersEstimate(FormationEstimate):
    """Outlier filter and range filter per leader; ``latency_compensation``: a range at
    its exchange midpoint (else when it arrives); ``project``: slant to horizontal."""

    def __init__(self, range_filter: CVFilterConfig, outlier: OutlierConfig,
                 leaders: tuple[int, ...], latency_compensation: bool, project: bool) -> None:
        self.range_filters = {i: HybridCVFilter(range_filter) for i in leaders}
        self.outliers = {i: SlidingWindowOutlierFilter(outlier) for i in leaders}
        self.leaders = leaders
        self.latency_compensation = latency_compensation
        self.project = project
        self.out_of_order = 0

    def fuse(self, t: float, m: RangeMeasurement, inputs: JointInputs | None,
             vertical: Vertical) -> Fused:
        t_range = m.t_mid if self.latency_compensation else t
        z, sigma = m.range, None
        f = self.range_filters[m.leader]
        if self.project and vertical.dz != 0.0:
            z = horizontal(m.range, vertical.dz)
            sigma = horizontal_sigma(m.range, vertical.dz, f.cfg.measurement_sigma,
                                     vertical.var ** 0.5)
        accepted = self.outliers[m.leader].check(t_range, z)
        longer = z > f.estimate(t_range)[0]  # False for nan
        if accepted:
            try:
                f.update(t_range, z, sigma)
            except ValueError:
                self.out_of_order += 1
        return Fused(accepted, accepted or longer)

    def ranges(self, t: float) -> list[tuple[float, float]]:
        return [self.range_filters[i].estimate(t) for i in self.leaders[:2]]

    def t_last(self, leader: int) -> float | None:
        return self.range_filters[leader].t_last

    def stale(self, t: float, leader: int, stale_after: float) -> bool:
        """No range of ``leader`` used for more than ``stale_after`` s, or none yet: each
        range filter predicts on its own."""
        t_last = self.t_last(leader)
        return t_last is None or t - t_last > stale_after

    def position(self, t: float, d: float) -> tuple[float, float, float] | None:
        """The two ranges solved for the point behind the leaders, sigma from their
        variances (:func:`~medusa_onboard.estimation.trilateration.trilaterate`)."""
        (z2, _), (z3, _) = self.ranges(t)
        f2, f3 = (self.range_filters[i] for i in self.leaders[:2])
        return trilaterate(z2, z3, d, f2.std(t), f3.std(t))

    def position_covariance(self, t: float, d: float) -> tuple[float, float, float] | None:
        """The range filters' variances through the trilateration's Jacobian, ``J
        diag(var) J'`` (:func:`~medusa_onboard.estimation.trilateration.
        trilateration_covariance`)."""
        (z2, _), (z3, _) = self.ranges(t)
        f2, f3 = (self.range_filters[i] for i in self.leaders[:2])
        return trilateration_covariance(z2, z3, d, f2.std(t), f3.std(t))

    def set_config(self, cfg: FollowerConfig) -> None:
        """Nothing to retune in place (the range filters keep their tuning)."""

    @property
    def rejected(self) -> int:
        return sum(o.rejected for o in self.outliers.values())
