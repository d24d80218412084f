"""The follower's formation heading, turn rate and crab angle (:class:`FollowerHeading`, a
part of :class:`~medusa_onboard.roles.follower.Follower`): the heading filter on the
piggybacked headings, or the path progress once synced (``formation_heading``), or the
range-only estimator (``heading_source = "ranges"``); the current feed-forward's crab angle
(``current_feedforward``).
"""

from __future__ import annotations

import math

from medusa_onboard.control.formation import FormationController
from medusa_onboard.estimation.heading_estimator import range_only_heading
from medusa_onboard.estimation.range_filter import HybridCVFilter
from medusa_onboard.guidance.path_progress import PathProgress
from medusa_onboard.roles.core_io import NavSample
from medusa_onboard.roles.estimate import FormationEstimate
from medusa_onboard.roles.follower_config import DEG, FollowerConfig


class FollowerHeading:
    """The formation heading and crab angle, on the state :class:`~medusa_onboard.roles.
    follower.Follower` keeps (the attributes below)."""

    cfg: FollowerConfig
    estimate: FormationEstimate
    formation: FormationController
    heading_filter: HybridCVFilter
    progress: PathProgress | None
    psi_f_hat: float
    current_ned: tuple[float, float] | None  # the current feed-forward's current [m/s]
    leader_crabs: dict[int, tuple[float, float]]  # leader: (t_rx [s], crab [rad])

    def _heading_update(self, t: float, heading: float) -> None:
        """A piggybacked heading [rad] dated ``t`` [s] into the heading filter (ValueError
        when older than its state) and the path progress."""
        self.heading_filter.update(t, heading)
        if self.progress is not None:
            self.progress.update(t, heading)

    def _psi_f_and_rate(self, t: float) -> tuple[float, float]:
        """Formation heading [rad] and turn rate [rad/s] from the piggybacked headings: the
        path progress when it is in use and synced, else the heading filter."""
        if self.progress is not None and self.progress.synced:
            return self.progress.heading(t)
        return self.heading_filter.estimate(t)

    def _psi_f_rate(self, t: float) -> float:
        """Formation turn rate [rad/s] from the heading filter (0 for the range-only source)."""
        if self.cfg.heading_source != "piggyback":
            return 0.0
        return self._psi_f_and_rate(t)[1]

    def _crab(self, dt: float, t: float, psi_f: float) -> float:
        """Heading offset [rad] that cancels the water current across the formation
        (``current_feedforward``; 0 when ``"off"``), at most ``max_crab_deg``. ``"leaders"``:
        the mean of the leaders' last piggybacked crab angles at most ``crab_max_age`` old
        at ``t`` [s] (0 if none is). ``"joint"``: the joint estimator's velocity bias turned
        to NED and low-passed (``current_time_constant``) as the current ``c``, then
        ``-asin(c_lateral / v_f)`` with ``c_lateral`` its component to starboard of
        ``psi_f`` [rad]."""
        cfg = self.cfg
        if cfg.current_feedforward == "leaders":
            fresh = [c for t_rx, c in self.leader_crabs.values() if t - t_rx <= cfg.crab_max_age]
            lim = cfg.max_crab_deg * DEG
            return max(-lim, min(lim, sum(fresh) / len(fresh))) if fresh else 0.0
        bias = self.estimate.bias(t) if cfg.current_feedforward == "joint" else None
        if bias is None:
            return 0.0
        assert cfg.speed_prior is not None  # the config's validator (joint)
        bx, by = bias
        c, s = math.cos(psi_f), math.sin(psi_f)
        north, east = c * bx - s * by, s * bx + c * by
        if self.current_ned is None:
            self.current_ned = (north, east)
        else:
            a = min(1.0, dt / cfg.current_time_constant)
            n0, e0 = self.current_ned
            self.current_ned = (n0 + a * (north - n0), e0 + a * (east - e0))
        lateral = -s * self.current_ned[0] + c * self.current_ned[1]
        lim = math.sin(cfg.max_crab_deg * DEG)
        return -math.asin(max(-lim, min(lim, lateral / cfg.speed_prior)))

    def _formation_heading(self, t: float, nav: NavSample, z: list[tuple[float, float]]) -> float:
        if self.cfg.heading_source == "piggyback" or len(z) < 2 or math.isnan(z[0][0] + z[1][0]):
            return self._psi_f_and_rate(t)[0]
        est = range_only_heading(
            z[0][0], z[1][0], z[0][1], z[1][1], self.cfg.d, nav.surge, nav.heading,
            self.formation.xi,
        )
        if est is None:  # too slow for the formulas: fall back to the last estimate or own heading
            return self.psi_f_hat if not math.isnan(self.psi_f_hat) else nav.heading
        return est
