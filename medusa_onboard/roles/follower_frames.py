"""What the follower does with a range's frame besides the range, and with a leader's
owtt frame (:class:`FollowerFrames`, a part of :class:`~medusa_onboard.roles.follower.
Follower`): the piggybacked heading and crab angle, the guard's range, and the one-way
pseudo-range into the estimator (``ranging.scheme = "owtt"``). Times [s] on the
follower's clock; ranges [m].
"""

from __future__ import annotations

from medusa_onboard.acoustics.messages import LeaderFrame
from medusa_onboard.acoustics.ranging import RangeMeasurement
from medusa_onboard.acoustics.schemes import PseudoRange
from medusa_onboard.roles.core_io import NavSample
from medusa_onboard.roles.estimate import FormationEstimate
from medusa_onboard.roles.follower_config import FollowerConfig
from medusa_onboard.roles.follower_telemetry import RangeEvent
from medusa_onboard.roles.guard import RangeGuard


class FollowerFrames:
    """On the state :class:`~medusa_onboard.roles.follower.Follower` keeps (below)."""

    cfg: FollowerConfig
    estimate: FormationEstimate
    guard: RangeGuard
    nav: NavSample | None
    last_ranges: dict[int, RangeMeasurement]  # the last of each leader (telemetry)
    leader_crabs: dict[int, tuple[float, float]]
    out_of_order: int
    _events: list[RangeEvent]
    # and its methods _heading_update (FollowerHeading), _joint_inputs, _vertical, _heard

    def _piggyback(self, t: float, m: RangeMeasurement) -> bool:
        """What a range's frame carries besides the range: the guard's range, the crab
        angle, the heading into the heading filter (at the frame's transmission with
        ``latency_compensation``); False when that heading is older than the filter's
        state (dropped)."""
        self.last_ranges[m.leader] = m
        self.guard.on_range(m.leader, m.t_mid, m.range)
        self.leader_crabs[m.leader] = (m.t_rx, m.crab)  # the frame's, whatever its range
        try:
            self._heading_update(m.t_rx if self.cfg.latency_compensation else t, m.heading)
        except ValueError:
            return False
        return True

    def _fuse_one_way(self, t: float, pr: PseudoRange, frame: LeaderFrame) -> None:
        """A leader frame's pseudo-range available at ``t`` [s] (``owtt``): its heading
        and crab as a reply's (:meth:`_fuse`), the pseudo-range into the estimator; the
        guard and the range log get it as a range (minus the estimated clock offset),
        dated at its reception."""
        m = RangeMeasurement(leader=pr.leader, range=pr.rho - self.estimate.clock_range(),
                             t_mid=pr.t_rx, t_rx=pr.t_rx, heading=frame.heading,
                             crab=frame.crab)
        if not self._piggyback(t, m):
            self.out_of_order += 1
        nav = self.nav
        inputs = None if nav is None else self._joint_inputs(t, nav)
        fused = self.estimate.fuse_one_way(t, pr, inputs, self._vertical(m.leader))
        self._heard(m, fused.consistent)
        self._events.append(RangeEvent(t, m, fused.accepted))
