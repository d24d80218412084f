"""What the follower tells its shell and the ground station: the columns of its logs, the
ranges it received (:class:`RangeEvent`), its mode transitions, its estimates and its
position (:class:`FollowerTelemetry`, a part of :class:`~medusa_onboard.roles.follower.
Follower`). :meth:`FollowerTelemetry.position_estimate` is the follower's position in the
formation frame and its 1-sigma, which the ground station places on the leaders' GNSS fixes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from medusa_onboard.acoustics.ranging import RangeMeasurement
from medusa_onboard.control.formation import FormationController
from medusa_onboard.guidance.path_progress import PathProgress
from medusa_onboard.guidance.paths import Path
from medusa_onboard.roles.estimate import FormationEstimate
from medusa_onboard.roles.follower_config import FollowerConfig
from medusa_onboard.roles.follower_depth import FollowerDepth
from medusa_onboard.roles.modes import Transition

ESTIMATE_COLUMNS = [
    "t", "z2_hat", "z3_hat", "psi_f_hat", "v_ref", "psi_ref", "eps_hat", "delta_hat", "xi",
    "depth", "depth_ref",
]
"""Columns of a follower's estimate log (``estimates.csv``): time [s] and :meth:`Follower.
estimates` [m, rad, m/s], in both shells."""
RANGE_LOG_COLUMNS = ["t", "t_mid", "leader", "range", "accepted", "heading"]
"""Columns of a follower's range log (``ranges.csv``): availability time and exchange
midpoint [s], leader sysid, range [m], accepted by the outlier filter or the joint
estimator's gate (1/0), piggybacked heading [rad]."""


@dataclass(frozen=True)
class RangeEvent:
    """A range the follower received, and whether the outlier filter (or, with the joint
    estimator, its gate) accepted it."""

    t: float  # when the range became available to the follower [s]
    measurement: RangeMeasurement
    accepted: bool



class FollowerTelemetry:
    """The follower's telemetry, read from the state :class:`~medusa_onboard.roles.follower.
    Follower` keeps (the attributes below, and its estimated ranges ``_range_estimates``)."""

    cfg: FollowerConfig
    estimate: FormationEstimate
    formation: FormationController
    depth: FollowerDepth
    path: Path | None
    progress: PathProgress | None
    psi_f_hat: float
    _ref: tuple[float, float] | None
    last_ranges: dict[int, RangeMeasurement]
    _events: list[RangeEvent]
    _transitions: list[Transition]

    def position_estimate(self, t: float) -> tuple[float, float, float] | None:
        """The follower's position in the formation frame at ``t`` [s] (origin at the
        leaders' midpoint, x along the formation heading, y to starboard) [m] and its
        1-sigma [m], from whichever estimator runs (:meth:`FormationEstimate.position`);
        None before it has one."""
        return self.estimate.position(t, self.cfg.d)

    def position_covariance(self, t: float) -> tuple[float, float, float] | None:
        """(sxx, sxy, syy) [m^2] of :meth:`position_estimate` in the formation frame
        (:meth:`FormationEstimate.position_covariance`); None when the estimator has none."""
        return self.estimate.position_covariance(t, self.cfg.d)

    def measured_ranges(self) -> dict[int, RangeMeasurement]:
        """The last range measured to each leader (slant [m], as received; ``owtt``: the
        pseudo-range minus the estimated clock offset), by leader id."""
        return self.last_ranges

    def position_ned(self, t: float) -> tuple[float, float, float] | None:
        """The follower's estimated position in the local NED frame at ``t`` [s] and its
        1-sigma [m]: :meth:`formation_midpoint` + R(psi_f_hat) q, q from
        :meth:`position_estimate` (x along the formation heading, y to starboard); None
        while either is unknown (no path progress, or not synced; no estimate yet)."""
        q = self.position_estimate(t)
        mid = self.formation_midpoint(t)
        psi = self.psi_f_hat
        if q is None or mid is None or not math.isfinite(psi):
            return None
        qx, qy, sd = q
        c, s = math.cos(psi), math.sin(psi)
        return mid[0] + c * qx - s * qy, mid[1] + s * qx + c * qy, sd

    def formation_midpoint(self, t: float) -> tuple[float, float] | None:
        """Where the follower's model of the formation puts the leaders' midpoint at ``t``
        [s]: the centre path at its modelled progress (local NED [m]); None before that is
        synced. Without the path progress (``formation_heading = "filter"``): the centre
        path at the plan's schedule, ``s = speed_prior t`` (None without path or speed)."""
        if self.progress is None:
            v = self.cfg.speed_prior
            if self.path is None or v is None:
                return None
            p = self.path.point(max(0.0, min(v * t, self.path.length)))
            return p[0], p[1]
        if not self.progress.synced:
            return None
        p = self.progress.path.point(self.progress.s(t))
        return p[0], p[1]

    def drain_events(self) -> list[RangeEvent]:
        """Ranges received since the last call (for logging by the shell)."""
        ev, self._events = self._events, []
        return ev

    def drain_transitions(self) -> list[Transition]:
        """Mode transitions since the last call (for logging by the shell); the first one,
        from the first tick, is the initial mode (``old`` None)."""
        tr, self._transitions = self._transitions, []
        return tr

    def estimates(self, t: float) -> dict[str, float]:
        """Estimates [m, rad, m/s]; ``v_ref``, ``psi_ref`` are what went to the inner loops
        (the law's, unless the mode changed them)."""
        (z2, _), (z3, _) = self._range_estimates(t)
        v_ref, psi_ref = self._ref or (self.formation.v_ref, self.formation.psi_ref)
        return {
            "z2_hat": z2,
            "z3_hat": z3,
            "psi_f_hat": self.psi_f_hat,
            "eps_hat": self.formation.eps,
            "delta_hat": self.formation.delta,
            "v_ref": v_ref,
            "psi_ref": psi_ref,
            "xi": self.formation.xi,
            "depth": math.nan if self.depth.reading is None else self.depth.reading,
            "depth_ref": self.depth.depth_ref,
        }
