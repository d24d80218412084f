"""The joint estimator behind :class:`~medusa_onboard.roles.estimate.FormationEstimate`:
one EKF of the follower's position relative to the leaders
(:mod:`medusa_onboard.estimation.joint`), started at a robust batch fit of its first
ranges (:mod:`medusa_onboard.estimation.start_fit`, ``robust_start``, the default) once
that fit is consistent and behind the baseline; until then :meth:`JointEstimate.
start_position` gives the follower what its start motion needs, and the estimate is not
``consistent``. Without the robust start the EKF starts at the goal on the first range.

Ranges are fused at their exchange midpoint as slant ranges with their vertical offset
(the filter's measurement model is the 3-D distance); its gate decides ``accepted``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from medusa_onboard.acoustics.ranging import RangeMeasurement
from medusa_onboard.estimation.joint import JointConfig, JointInputs, JointRangeFilter
from medusa_onboard.estimation.slant import slant
from medusa_onboard.estimation.start_fit import StartConfig, StartFit
from medusa_onboard.roles.estimate import FormationEstimate, Fused, Vertical

if TYPE_CHECKING:
    from medusa_onboard.roles.follower_config import FollowerConfig


class JointEstimate(FormationEstimate):
    """The joint EKF and its robust start for leaders ``leaders[:2]`` (port, starboard),
    side ``d`` [m], planned formation speed ``v_f`` [m/s]."""

    def __init__(self, joint: JointConfig, start: StartConfig, d: float, v_f: float,
                 leaders: tuple[int, ...], goal: tuple[float, float] | None = None) -> None:
        """``goal``: the slot's position [m, formation frame] (None: the paper's apex)."""
        self.start_cfg = start
        self.d = d
        self.v_f = v_f
        self.leaders = tuple(leaders[:2])
        self.joint = JointRangeFilter(joint, d, v_f, self.leaders, goal)
        self.start_fit = self._new_start_fit()

    def _new_start_fit(self) -> StartFit | None:
        if not self.start_cfg.enabled:
            return None
        a, b = self.leaders
        return StartFit(self.start_cfg, self.d, self.v_f, (a, b))

    # -- ranges ---------------------------------------------------------------------------
    def fuse(self, t: float, m: RangeMeasurement, inputs: JointInputs | None,
             vertical: Vertical) -> Fused:
        """Into the robust start while it runs (``accepted``: an inlier of its fit; any
        range is consistent: there is no estimate to judge it yet), else into the EKF
        (started at the goal on the first range without the robust start)."""
        joint = self.joint
        if self.start_fit is not None:
            if inputs is None:
                return Fused(False, False)
            return Fused(self._fuse_start(t, m, inputs, vertical), True)
        if not joint.started and inputs is not None:
            joint.start(min(m.t_mid, t), inputs)
        if not joint.started:
            return Fused(False, False)
        decision = joint.update(m.leader, m.t_mid, m.range, vertical.dz, vertical.var)
        return Fused(decision.accepted, decision.accepted or decision.innovation > 0.0)

    def _fuse_start(self, t: float, m: RangeMeasurement, inputs: JointInputs,
                    vertical: Vertical) -> bool:
        """A range into the robust start; the EKF started at its fit once it is consistent
        and behind the baseline by ``handover_behind`` (then the start is done:
        ``start_fit`` None). True when the range is one of the fit's inliers."""
        fit = self.start_fit
        assert fit is not None
        if not fit.started:
            fit.step(min(m.t_mid, t), inputs)
        res = fit.add(m.leader, m.t_mid, m.range, vertical.dz)
        if res is None:
            return True
        if res.consistent and res.q[0] < -fit.cfg.handover_behind:
            self.joint.start(m.t_mid, inputs, res.q, res.cov, fit.t_last)
            self.start_fit = None
        predicted = slant(math.dist(res.q, fit.anchors[m.leader]), vertical.dz)
        return abs(m.range - predicted) <= fit.cfg.trunc * fit.cfg.sigma

    def step(self, t: float, inputs: JointInputs) -> None:
        if self.joint.started:
            self.joint.step(t, inputs)
        if self.start_fit is not None and self.start_fit.started:
            self.start_fit.step(t, inputs)

    # -- outputs --------------------------------------------------------------------------
    def ranges(self, t: float) -> list[tuple[float, float]]:
        """The EKF's predicted ranges (rate nan); nan until it is ready."""
        if not self.joint.ready:
            return [(math.nan, math.nan)] * 2
        return [(z, math.nan) for z in self.joint.ranges(t)]

    def t_last(self, leader: int) -> float | None:
        if self.start_fit is not None:
            return self.start_fit.t_last.get(leader)
        return self.joint.t_fused(leader)

    def stale(self, t: float, leader: int, stale_after: float) -> bool:
        """One position estimate, which the other leader's ranges and the dead reckoning
        keep (its covariance says how well): stale only while the last ranges of
        ``leader`` were long (the estimate disagrees with them) and none was used for
        ``stale_after``, or no range of either leader was used for that long. (Coasting at
        the speed integrator on a leader merely unheard ran the follower into the
        formation at a wound-up speed.) Before the hand-over: per leader, as the range
        filters."""
        t_last = self.t_last(leader)
        old = t_last is None or t - t_last > stale_after
        if self.start_fit is not None:
            return old
        known = [x for x in (self.t_last(i) for i in self.leaders) if x is not None]
        silent = not known or t - max(known) > stale_after
        return silent or (old and self.joint.rejecting(leader))

    def position(self, t: float, d: float) -> tuple[float, float, float] | None:
        """The EKF's position and its worst-axis sigma; None before it is ready (with the
        robust start: before it handed over)."""
        if not self.joint.ready:
            return None
        qx, qy = (float(v) for v in self.joint.state(t)[:2])
        return qx, qy, self.joint.position_sigma()

    def position_covariance(self, t: float, d: float) -> tuple[float, float, float] | None:
        """The EKF's P[:2, :2] (the head state's, as :meth:`position`'s sigma)."""
        return self.joint.position_covariance() if self.joint.ready else None

    def sigma(self) -> float | None:
        return self.joint.position_sigma() if self.joint.started else None

    @property
    def consistent(self) -> bool:
        return self.start_fit is None

    def start_position(self, t: float) -> tuple[tuple[float, float] | None, bool,
                                                 float | None] | None:
        fit = self.start_fit
        if fit is None:
            return None
        return fit.position(t), fit.consistent, fit.nearest(t)

    def bias(self, t: float) -> tuple[float, float] | None:
        if not self.joint.ready:
            return None
        bx, by = (float(v) for v in self.joint.state(t)[2:4])
        return bx, by

    def restart(self) -> None:
        """Drop the EKF: it starts again from the next ranges (the robust start, or the
        goal)."""
        self.joint = JointRangeFilter(self.joint.cfg, self.d, self.v_f, self.leaders,
                                      self.joint.slot_goal)
        self.start_fit = self._new_start_fit()

    @property
    def restartable(self) -> bool:
        return self.joint.started

    def set_config(self, cfg: FollowerConfig) -> None:
        """The EKF's noises and side in place (its state kept)."""
        self.d = cfg.d
        self.joint.set_config(cfg.joint)
        self.joint.set_side(cfg.d)

    @property
    def rejected(self) -> int:
        return self.joint.stats.rejected
