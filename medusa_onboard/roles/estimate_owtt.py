"""The ``owtt`` estimator behind :class:`~medusa_onboard.roles.estimate.FormationEstimate`:
:class:`~medusa_onboard.estimation.owtt.OwttFilter` (position in the formation frame,
the follower's clock offset and drift) on the leaders' one-way pseudo-ranges
(:meth:`OwttEstimate.fuse_one_way`) and the occasional two-way ranges (:meth:`fuse`).

Frame: the joint estimator's formation frame (origin the leaders' midpoint, x along the
formation heading psi_f, y to starboard, metres). Started on the first sensors at the
follower's slot (``slot`` (r2, r3), None: the paper's triangle behind the midpoint), with
the filter's prior sigma: the follower starts at its slot in every owtt mission (a
robust batch fit of one-way ranges would need the clock it is to estimate).

Velocity input (the joint estimator's process model, :class:`~medusa_onboard.estimation.
joint.JointInputs`): ``q' = (u cos(psi - psi_f) - v_f + omega qy, u sin(psi - psi_f) -
omega qx)`` with the follower's surge ``u`` and heading ``psi``, the formation heading
``psi_f`` and its rate ``omega``, the planned formation speed ``v_f`` [m/s]; held between
ticks (zero before the first formation heading).

Timing: a measurement is fused at the filter's time (the last tick) when it is older
(a pseudo-range is received a control period before its delivery at most; a two-way
range's midpoint is about a second old): the relative velocity in formation is a few
cm/s, so the dating error is a few cm at most, below the range noise. Times [s] on the
follower's clock, which is what the filter's clock state is relative to.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from medusa_onboard.acoustics.ranging import RangeMeasurement
from medusa_onboard.acoustics.schemes import PseudoRange
from medusa_onboard.estimation.joint import JointInputs
from medusa_onboard.estimation.owtt import OwttFilter, OwttFilterConfig
from medusa_onboard.guidance.slots import position_from_ranges
from medusa_onboard.roles.estimate import FormationEstimate, Fused, Vertical

if TYPE_CHECKING:
    from medusa_onboard.roles.follower_config import FollowerConfig


def slot_position(slot: tuple[float, float] | None, d: float) -> tuple[float, float]:
    """The slot's (x, y) [m] in the formation frame; None = (d, d), the paper's."""
    r2, r3 = (d, d) if slot is None else slot
    return position_from_ranges(r2, r3, d)


class OwttEstimate(FormationEstimate):
    """OwttFilter for leaders ``leaders[:2]`` (port, starboard), side ``d`` [m], planned
    formation speed ``v_f`` [m/s], started at ``slot``."""

    def __init__(self, cfg: OwttFilterConfig, d: float, v_f: float,
                 leaders: tuple[int, ...], slot: tuple[float, float] | None) -> None:
        self.cfg = cfg
        self.d = d
        self.v_f = v_f
        self.leaders = tuple(leaders[:2])
        self.slot = slot
        self.filter: OwttFilter | None = None
        self._inputs: JointInputs | None = None
        self._t_fused: dict[int, float] = {}
        self.one_way_fused = 0
        self.two_way_fused = 0

    def _started(self, t: float, inputs: JointInputs | None) -> OwttFilter | None:
        if self.filter is None and inputs is not None:
            self.filter = OwttFilter(self.cfg, self.d, slot_position(self.slot, self.d), t,
                                     self.leaders)
        if inputs is not None:
            self._inputs = inputs
        return self.filter

    def _velocity(self) -> tuple[float, float]:
        f, i = self.filter, self._inputs
        if f is None or i is None or not math.isfinite(i.psi_f + i.omega):
            return 0.0, 0.0  # no formation heading yet: held still
        qx, qy = f.position
        a = i.heading - i.psi_f
        return (i.surge * math.cos(a) - self.v_f + i.omega * qy,
                i.surge * math.sin(a) - i.omega * qx)

    def step(self, t: float, inputs: JointInputs) -> None:
        """Propagate to ``t`` with the velocity of the held inputs, then hold ``inputs``."""
        f = self._started(t, None if self.filter is not None else inputs)
        if f is not None and t > f.t:
            f.predict(t, self._velocity())
        self._inputs = inputs

    def _fuse(self, leader: int, t: float, z: float, inputs: JointInputs | None,
              vertical: Vertical, one_way: bool) -> Fused:
        f = self._started(t, inputs)
        if f is None or leader not in self.leaders:
            return Fused(False, False)
        when = max(t, f.t)
        if when > f.t:
            f.predict(when, self._velocity())
        before = self._predicted(leader, vertical, one_way)
        ok = (f.update_one_way(leader, when, z, vertical.dz) if one_way
              else f.update_two_way(leader, when, z, vertical.dz))
        if ok:
            self._t_fused[leader] = when
            if one_way:
                self.one_way_fused += 1
            else:
                self.two_way_fused += 1
        return Fused(ok, ok or z > before)

    def _predicted(self, leader: int, vertical: Vertical, one_way: bool) -> float:
        f = self.filter
        assert f is not None
        diff = f.x[:2] - f.p[leader]
        r = math.sqrt(float(diff @ diff) + vertical.dz ** 2)
        return r + (float(f.x[2]) if one_way else 0.0)

    def fuse(self, t: float, m: RangeMeasurement, inputs: JointInputs | None,
             vertical: Vertical) -> Fused:
        """A two-way range (clock-free) dated at its exchange midpoint."""
        return self._fuse(m.leader, m.t_mid, m.range, inputs, vertical, one_way=False)

    def fuse_one_way(self, t: float, pr: PseudoRange, inputs: JointInputs | None,
                     vertical: Vertical) -> Fused:
        """A pseudo-range received at ``pr.t_rx``."""
        return self._fuse(pr.leader, pr.t_rx, pr.rho, inputs, vertical, one_way=True)

    def clock_range(self) -> float:
        """The clock offset times the sound speed [m] (0 before the start): what a
        pseudo-range has on top of the range."""
        return 0.0 if self.filter is None else float(self.filter.x[2])

    # -- outputs --------------------------------------------------------------------------
    def ranges(self, t: float) -> list[tuple[float, float]]:
        if self.filter is None:
            return [(math.nan, math.nan)] * 2
        return [(z, math.nan) for z in self.filter.ranges()]

    def t_last(self, leader: int) -> float | None:
        return self._t_fused.get(leader)

    def stale(self, t: float, leader: int, stale_after: float) -> bool:
        """Stale while no range of either leader was used for ``stale_after`` (one
        position estimate: the other leader's pseudo-ranges keep it, as the joint's)."""
        known = list(self._t_fused.values())
        return not known or t - max(known) > stale_after

    def position(self, t: float, d: float) -> tuple[float, float, float] | None:
        if self.filter is None:
            return None
        qx, qy = self.filter.position
        return qx, qy, self._sigma()

    def _sigma(self) -> float:
        assert self.filter is not None
        return math.sqrt(max(float(self.filter.P[0, 0]), float(self.filter.P[1, 1])))

    def sigma(self) -> float | None:
        return None if self.filter is None else self._sigma()

    def position_covariance(self, t: float, d: float) -> tuple[float, float, float] | None:
        """The filter's P[:2, :2] (what :meth:`position`'s sigma is the worst axis of)."""
        if self.filter is None:
            return None
        P = self.filter.P
        return float(P[0, 0]), float(P[0, 1]), float(P[1, 1])

    def set_config(self, cfg: FollowerConfig) -> None:
        """The side d in place (the leaders' positions in the frame); the state kept."""
        self.d = cfg.d
        if self.filter is not None:
            a, b = self.leaders
            self.filter.p[a][1] = -0.5 * cfg.d
            self.filter.p[b][1] = 0.5 * cfg.d

    @property
    def rejected(self) -> int:
        return 0 if self.filter is None else self.filter.rejected
