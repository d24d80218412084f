"""The follower's position estimators behind one interface: "where am I in the formation,
and how sure".

The role core (:mod:`medusa_onboard.roles.follower`) asks only this; the two estimators
are rooms of their own:

- :class:`~medusa_onboard.roles.estimate_ranges.RangeFiltersEstimate`: the paper's, a
  sliding-window outlier filter and a hybrid range filter per leader;
- :class:`~medusa_onboard.roles.estimate_joint.JointEstimate`: one EKF of the follower's
  position relative to the leaders, started at a robust batch fit of its first ranges;
- :class:`~medusa_onboard.roles.estimate_owtt.OwttEstimate` (``ranging.scheme = "owtt"``):
  position and clock from the leaders' one-way pseudo-ranges and two-way ranges.

Each range arrives as measured (a *slant* range between transducers, in 3-D) with the
vertical offset ``dz`` [m] between the follower's transducer and the leader's and its
variance ``dz_var`` [m^2] (:class:`Vertical`); what comes out is horizontal: the ranges
z2_hat, z3_hat the formation law acts on and the position in the formation frame (origin
at the leaders' midpoint, x along the formation heading, y to starboard, metres).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING

from medusa_onboard.acoustics.ranging import RangeMeasurement
from medusa_onboard.acoustics.schemes import PseudoRange
from medusa_onboard.estimation.joint import JointInputs

if TYPE_CHECKING:
    from medusa_onboard.roles.follower_config import FollowerConfig


@dataclass(frozen=True)
class Vertical:
    """The vertical offset of one range: ``dz`` [m] = the follower's transducer depth minus
    the leader's (positive: the follower deeper), ``var`` [m^2] its variance (the depth
    sensor's). ``SURFACE`` (0, 0): the paper's plane."""

    dz: float = 0.0
    var: float = 0.0


SURFACE = Vertical()


@dataclass(frozen=True)
class Fused:
    """What an estimator did with a range: ``accepted`` (used; the range log's column) and
    ``consistent`` (consistent with the estimate: used, or longer than predicted, which
    multipath explains and which proves the leader is there; the modes count a leader's
    silence from the last consistent range)."""

    accepted: bool
    consistent: bool


class FormationEstimate(ABC):
    """One follower position estimator (see the module docstring)."""

    out_of_order: int = 0  # ranges older than the estimator's state, dropped

    @abstractmethod
    def fuse(self, t: float, m: RangeMeasurement, inputs: JointInputs | None,
             vertical: Vertical) -> Fused:
        """Range ``m`` (slant, dated at its exchange midpoint) available at ``t`` [s];
        ``inputs`` the dead reckoning's at ``t`` (None before the first sensors)."""

    def fuse_one_way(self, t: float, pr: PseudoRange, inputs: JointInputs | None,
                     vertical: Vertical) -> Fused:
        """A one-way pseudo-range (``owtt``: range plus the clock offset times c)
        available at ``t`` [s]; an estimator without a clock state uses none."""
        return Fused(False, False)

    def clock_range(self) -> float:
        """The follower's clock offset times the sound speed [m] the estimator holds
        (0: it has no clock state); a pseudo-range minus it is a range."""
        return 0.0

    def step(self, t: float, inputs: JointInputs) -> None:
        """Every control tick at ``t`` [s]: propagate with ``inputs`` (held from then on).
        Nothing by default (filters that predict on demand)."""
        return None

    @abstractmethod
    def ranges(self, t: float) -> list[tuple[float, float]]:
        """(z_hat [m], rate [m/s]) per leader (the first two), horizontal; nan unknown."""

    @abstractmethod
    def t_last(self, leader: int) -> float | None:
        """Time [s] of the last range of ``leader`` the estimator used, None if none."""

    @abstractmethod
    def stale(self, t: float, leader: int, stale_after: float) -> bool:
        """True when the law should coast instead of acting on ``leader``'s estimate."""

    @abstractmethod
    def position(self, t: float, d: float) -> tuple[float, float, float] | None:
        """(qx, qy) [m] in the formation frame at ``t`` [s] and a 1-sigma [m]; None before
        there is one."""

    def position_covariance(self, t: float, d: float) -> tuple[float, float, float] | None:
        """(sxx, sxy, syy) [m^2] of :meth:`position` in the formation frame (x along the
        formation heading, y to starboard) at ``t`` [s], side ``d`` [m]; None when there
        is none (no estimate yet, or not finite). Telemetry only: pure, the estimate
        untouched."""
        return None

    def sigma(self) -> float | None:
        """Worst-axis position std [m] for the modes (None: the estimator has none)."""
        return None

    @property
    def consistent(self) -> bool:
        """False while the estimate is not yet to be trusted (a start not handed over)."""
        return True

    def start_position(self, t: float) -> tuple[tuple[float, float] | None, bool,
                                                 float | None] | None:
        """Before the estimate is consistent: (the fitted position or None, whether the
        fit is consistent, the shortest recent range [m]) for the start motion; None when
        the estimator has no start phase (the law runs)."""
        return None

    def bias(self, t: float) -> tuple[float, float] | None:
        """Velocity bias (current) [m/s] in the formation frame, None if not estimated."""
        return None

    def restart(self) -> None:
        """Forget the estimate: start afresh from the next ranges (after a long loss).
        Nothing by default (an estimator without a start phase)."""
        return None

    @property
    def restartable(self) -> bool:
        """True when :meth:`restart` drops a running estimate."""
        return False

    @abstractmethod
    def set_config(self, cfg: FollowerConfig) -> None:
        """Tuning from now on (a parameter set): the side d and the estimator's noises;
        the state is kept."""

    @property
    def rejected(self) -> int:
        """Ranges rejected so far (both leaders)."""
        return 0
