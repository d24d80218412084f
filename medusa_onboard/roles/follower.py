"""The follower's role core: ranging master, estimators, formation law, inner loops.

Data flow (paper Fig. 3): acoustic replies -> ranging (TDMA, two-way ranges) -> outlier
filter -> hybrid range filters (continuous z2_hat, z3_hat) and heading filter on the
piggybacked headings (psi_f_hat) -> formation law (v_ref, psi_ref) -> inner loops ->
thruster commands.

Variants behind switches (the paper's choices are the defaults):
- ``latency_compensation``: fuse a range at the midpoint of its exchange (back-dated)
  instead of when it arrives; the heading at the reply's transmission.
- ``heading_source = "ranges"``: the range-only estimator of II-D instead of the piggyback.
- ``estimator = "joint"``: one EKF of the follower's position relative to the leaders
  (:mod:`medusa_onboard.estimation.joint`) predicts z2_hat, z3_hat for the formation law,
  instead of the outlier filter and the two range filters (which it then bypasses). It
  always fuses a range at its exchange midpoint; its gate decides ``accepted`` in the range
  log. Needs the piggybacked heading and ``speed_prior`` (the planned formation speed).
  With ``robust_start`` (the default) the EKF starts at a robust batch fit of the first
  ranges (:mod:`medusa_onboard.estimation.start_fit`; ``accepted``: an inlier of it) once
  it is consistent and behind the baseline; until then the follower runs the start motion
  (:mod:`medusa_onboard.estimation.start_motion`, also while lost and coasting) instead of
  the law, and its mode cannot become in_formation.
- ``formation_heading = "path"``: psi_f_hat and the turn rate from the formation's
  progress along its planned centre path (:mod:`medusa_onboard.guidance.path_progress`,
  corrected by the piggybacked headings) instead of the heading filter, which stays the
  fallback while the progress is not synced. Needs the centre path (the plan gives it),
  the piggybacked heading and ``speed_prior``; meant for leaders that piggyback their
  path's heading (``piggyback = "path"``).
- ``current_feedforward``: steer the formation heading plus a crab angle against the water
  current: ``"joint"`` from the joint estimator's velocity bias, ``"leaders"`` the mean of
  the crab angles the leaders piggyback on their replies (``piggyback = "path"``; each
  used while younger than ``crab_max_age``), instead of holding a cross-current by a
  standing delta error (``"off"``, the paper).

Modes (:mod:`medusa_onboard.roles.modes`, ``modes`` in the config): updated every tick after
the estimates; ``waiting`` keeps the thrusters off, ``degraded`` caps the law's speed
reference, ``lost`` goes on a while on dead reckoning (or on the formation heading at a
safe speed), then stops (or stops at once), ``abort`` stops for good; the transitions are
drained by the shell (:meth:`Follower.drain_transitions`). Every ping carries the mode
(its status field) to the leaders. With ``leaders_pause_after`` (the plan sets it when the
leaders pause while the follower is lost) the path progress holds still while the follower
has been lost longer than that; lost for ``reacquire_after`` the joint estimator starts
afresh from the next range.

Commands (:mod:`medusa_onboard.roles.commands`, :meth:`Follower.command`): arm / disarm
(disarmed: thrusters at zero whatever the mode), hold / resume (mode ``hold``), abort,
start (``start_on_command``), set d (the formation law's and the estimator's side).
:meth:`Follower.position_estimate` is the follower's position in the formation frame and
its 1-sigma, which the ground station places on the leaders' GNSS fixes.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

from pydantic import Field, field_validator, model_validator

from medusa_onboard.acoustics.messages import AcousticCodec, RangePing, RangeReply
from medusa_onboard.acoustics.ranging import RangeMeasurement, RangingConfig, RangingMaster
from medusa_onboard.common.config import ConfigError, Model, with_value
from medusa_onboard.control.formation import (
    FormationController,
    FormationGains,
    formation_errors,
)
from medusa_onboard.control.inner_loops import InnerLoopGains, InnerLoops
from medusa_onboard.control.vehicle_model import VehicleModel
from medusa_onboard.estimation.heading_estimator import range_only_heading
from medusa_onboard.estimation.joint import JointConfig, JointInputs
from medusa_onboard.estimation.outlier import OutlierConfig
from medusa_onboard.estimation.range_filter import CVFilterConfig, HybridCVFilter
from medusa_onboard.estimation.start_fit import StartConfig
from medusa_onboard.estimation.start_motion import start_velocity, to_command
from medusa_onboard.guidance.path_progress import PathProgress, PathProgressConfig
from medusa_onboard.guidance.paths import Path
from medusa_onboard.roles.commands import ABORTED, Command, CommandResult
from medusa_onboard.roles.core_io import NavSample, TickOutput, Transmission
from medusa_onboard.roles.estimate import FormationEstimate, Vertical
from medusa_onboard.roles.estimate_joint import JointEstimate
from medusa_onboard.roles.estimate_ranges import RangeFiltersEstimate
from medusa_onboard.roles.follower_depth import DepthConfig, FollowerDepth
from medusa_onboard.roles.guard import GuardConfig, RangeGuard
from medusa_onboard.roles.modes import (
    MODE_CODES,
    FollowerModeConfig,
    FollowerModes,
    Mode,
    ModeInputs,
    Transition,
)

DEG = math.pi / 180.0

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


class FollowerConfig(Model):
    sysid: int = Field(1, ge=1, le=255)
    d: float = Field(13.0, gt=0, description="side of the triangle [m]")
    heading_source: Literal["piggyback", "ranges"] = "piggyback"
    estimator: Literal["ranges", "joint"] = Field(
        "ranges",
        description="what gives z2_hat, z3_hat: 'ranges' = outlier filter and one range "
        "filter per leader (the paper), 'joint' = the joint EKF of the follower's position",
    )
    formation_heading: Literal["filter", "path"] = Field(
        "filter",
        description="what gives psi_f_hat and the turn rate: 'filter' = the heading filter "
        "on the piggybacked headings (the paper), 'path' = the formation's progress along "
        "the planned centre path, corrected by them",
    )
    current_feedforward: Literal["off", "joint", "leaders"] = Field(
        "off",
        description="steer the formation heading plus a crab angle against the water "
        "current instead of leaving it to a standing delta error: 'off' (the paper), "
        "'joint' = -asin(b_y / v_f) from the cross-formation velocity bias b_y of the joint "
        "estimator (needs estimator 'joint'), 'leaders' = the mean of the crab angles the "
        "leaders piggyback (piggyback 'path'; those younger than crab_max_age); true and "
        "false are read as 'joint' and 'off'",
    )
    crab_max_age: float = Field(
        30.0, gt=0,
        description="current_feedforward 'leaders' uses a leader's last crab angle while "
        "its reply is at most this old [s]; 0 crab when neither is",
    )
    current_time_constant: float = Field(
        120.0, gt=0,
        description="the current feed-forward uses the bias low-passed in NED with this "
        "time constant [s] (a steady current; the estimator's noise averaged out)",
    )
    max_crab_deg: float = Field(
        30.0, gt=0, lt=90, description="limit of the current feed-forward's crab angle [deg]"
    )
    latency_compensation: bool = False
    speed_prior: float | None = Field(
        None, gt=0, description="planned formation speed [m/s], set from the mission plan"
    )
    use_speed_prior: bool = Field(
        False, description="start the speed integrator xi at speed_prior instead of xi_initial"
    )
    stale_after: float = Field(
        math.inf, gt=0,
        description="coast with the formation while a range is older than this [s] (joint "
        "estimator: while the newest of both leaders is, or a leader's whose last ranges "
        "were rejected); inf = always act on the filters' prediction (the paper)",
    )
    ranging: RangingConfig = RangingConfig()
    range_filter: CVFilterConfig = CVFilterConfig()
    heading_filter: CVFilterConfig = CVFilterConfig(
        process_noise=(2.0 * DEG) ** 2, measurement_sigma=3.0 * DEG, initial_rate_sigma=2.0 * DEG
    )
    outlier: OutlierConfig = OutlierConfig()
    joint: JointConfig = JointConfig()
    robust_start: StartConfig = StartConfig()
    path_progress: PathProgressConfig = PathProgressConfig()
    formation: FormationGains = FormationGains()
    inner_loops: InnerLoopGains = InnerLoopGains()
    modes: FollowerModeConfig = FollowerModeConfig()
    guard: GuardConfig = GuardConfig()
    depth: DepthConfig = DepthConfig()
    start_on_command: bool = Field(
        False, description="stay in waiting until the ground station's start command "
        "(false: leave it at the first range)",
    )
    leaders_pause_after: float | None = Field(
        None, ge=0, description="the leaders pause on their path once the follower has "
        "been lost this long [s]; None = they never pause (set by the plan from "
        "leaders.core)",
    )
    leaders_pause_after_degraded: float | None = Field(
        None, ge=0, description="the leaders pause once the follower has been degraded "
        "this long [s], and the follower holds still; None = neither (set by the plan from "
        "leaders.core.pause_after_degraded)",
    )

    @field_validator("current_feedforward", mode="before")
    @classmethod
    def _feedforward_of_bool(cls, v: object) -> object:
        """The switch was a bool before 'leaders': true = 'joint', false = 'off'."""
        if isinstance(v, bool):
            return "joint" if v else "off"
        return v

    @model_validator(mode="after")
    def _switch_needs(self) -> FollowerConfig:
        for name, on in (("estimator 'joint'", self.estimator == "joint"),
                         ("formation_heading 'path'", self.formation_heading == "path")):
            if not on:
                continue
            if self.heading_source != "piggyback":
                raise ValueError(f"{name} needs heading_source 'piggyback'")
            if self.speed_prior is None:
                raise ValueError(f"{name} needs speed_prior (the planned formation speed; a "
                                 "mission plan sets it)")
        if self.estimator == "joint" and len(self.ranging.leaders) < 2:
            raise ValueError("estimator 'joint' needs two leaders")
        if self.current_feedforward == "joint" and self.estimator != "joint":
            raise ValueError("current_feedforward 'joint' needs estimator 'joint' (its "
                             "velocity bias)")
        if self.current_feedforward == "leaders" and self.heading_source != "piggyback":
            raise ValueError("current_feedforward 'leaders' needs heading_source 'piggyback' "
                             "(the crab angle rides on the replies whose heading it uses)")
        return self


class Follower:
    """Deterministic follower core; see :mod:`medusa_onboard.roles.core_io` for the interface."""

    def __init__(
        self, cfg: FollowerConfig, model: VehicleModel | None = None, path: Path | None = None
    ) -> None:
        """``path``: the formation's centre path (needed by ``formation_heading = "path"``)."""
        self.cfg = cfg
        model = model or VehicleModel()
        self.codec = AcousticCodec(cfg.sysid, known_systems=cfg.ranging.leaders)
        self.ranging = RangingMaster(cfg.ranging, cfg.sysid)
        self.estimate = self._new_estimate(cfg)
        self.depth = FollowerDepth(cfg.depth, model)
        self._acquired = False  # in_formation once: the dive may start
        self.path = path
        self.heading_filter = HybridCVFilter(cfg.heading_filter, angular=True)
        self.progress: PathProgress | None = None
        if cfg.formation_heading == "path":
            if path is None:
                raise ValueError("formation_heading 'path' needs the centre path of the plan")
            assert cfg.speed_prior is not None  # the config's validator
            self.progress = PathProgress(cfg.path_progress, path, cfg.speed_prior)
        self.formation = FormationController(cfg.formation, cfg.d)
        if cfg.use_speed_prior and cfg.speed_prior is not None:
            self.formation.xi = cfg.speed_prior
        self.inner = InnerLoops(cfg.inner_loops, model)
        self.nav: NavSample | None = None
        self._t_tick: float | None = None
        self.last_range: RangeMeasurement | None = None
        self.psi_f_hat = math.nan
        self.current_ned: tuple[float, float] | None = None  # current feed-forward [m/s]
        self.leader_crabs: dict[int, tuple[float, float]] = {}  # leader: (t_rx [s], crab [rad])
        self.out_of_order = 0  # ranges older than a filter's state (range or heading)
        self._events: list[RangeEvent] = []
        self.modes = FollowerModes(cfg.modes, started=not cfg.start_on_command,
                                   hold_after_degraded=cfg.leaders_pause_after_degraded)
        self.guard = RangeGuard(cfg.guard, cfg.d)
        self.armed = True  # disarmed: thrusters at zero whatever the mode
        self._transitions: list[Transition] = []
        self._initial_mode_logged = False
        self._lost_heading = math.nan  # hold_heading's heading [rad]
        self._ref: tuple[float, float] | None = None  # (v_ref, psi_ref) set by the mode
        self._ref_prev: tuple[float, float] | None = None  # the last tick's
        self._t_consistent: dict[int, float] = {}  # leader: last consistent range's t_mid
        self._travel = 0.0  # distance moved since the last consistent range [m, own DR]

    # -- events ---------------------------------------------------------------------------
    def on_sensors(self, nav: NavSample) -> None:
        self.nav = nav

    def on_packet(self, t: float, t_rx: float, packet: bytes,
                  t_rx_modem: float | None = None) -> list[Transmission]:
        """A packet delivered at ``t`` whose reception started at ``t_rx`` [s, vehicle
        clock] (``t_rx_modem`` [s] on the modem's own clock, if it has one)."""
        for msg in self.codec.decode(packet):
            if isinstance(msg, RangeReply):
                m = self.ranging.on_reply(t_rx, msg, t_rx_modem)
                if m is not None:
                    self._fuse(t, m)
        return []

    @staticmethod
    def _new_estimate(cfg: FollowerConfig) -> FormationEstimate:
        """The position estimator the config names (``estimator``)."""
        if cfg.estimator == "joint":
            assert cfg.speed_prior is not None  # the config's validator
            return JointEstimate(cfg.joint, cfg.robust_start, cfg.d, cfg.speed_prior,
                                 cfg.ranging.leaders)
        return RangeFiltersEstimate(cfg.range_filter, cfg.outlier, cfg.ranging.leaders,
                                    cfg.latency_compensation, cfg.depth.slant_projection)

    def _fuse(self, t: float, m: RangeMeasurement) -> None:
        """A range available at ``t`` [s]: the guard, the piggybacked crab angle, the
        heading filter (the heading at the reply's transmission with
        ``latency_compensation``), then the position estimator (with the range's vertical
        offset, and the dead reckoning's inputs on that heading)."""
        self.last_range = m
        self.guard.on_range(m.leader, m.t_mid, m.range)
        self.leader_crabs[m.leader] = (m.t_rx, m.crab)  # the frame's, whatever its range
        late = self.estimate.out_of_order
        try:
            self._heading_update(m.t_rx if self.cfg.latency_compensation else t, m.heading)
        except ValueError:
            late -= 1
        nav = self.nav
        inputs = None if nav is None else self._joint_inputs(t, nav)
        fused = self.estimate.fuse(t, m, inputs, self._vertical(m.leader))
        if self.estimate.out_of_order != late:
            self.out_of_order += 1
        self._heard(m, fused.consistent)
        self._events.append(RangeEvent(t, m, fused.accepted))

    def _vertical(self, leader: int) -> Vertical:
        """The vertical offset of a range to ``leader`` now (:meth:`FollowerDepth.vertical`)."""
        return self.depth.vertical(leader)

    def _heard(self, m: RangeMeasurement, consistent: bool) -> None:
        """Keep the exchange time of a range consistent with the estimate: used, or
        rejected as too long (multipath only lengthens a range: the leader is there).
        The modes count a leader's silence from it, so an outlier storm, whose ranges
        the estimator rejects for a while, is not taken for a silent channel."""
        if consistent:
            self._travel = 0.0
            self._t_consistent[m.leader] = max(m.t_mid, self._t_consistent.get(m.leader, m.t_mid))

    def _start_motion(self, t: float, dt: float, nav: NavSample, psi_f: float,
                      start: tuple[tuple[float, float] | None, bool, float | None]
                      ) -> tuple[float, float]:
        """Thruster commands [%] before the robust start hands over: the motion of
        :func:`~medusa_onboard.estimation.start_motion.start_velocity` on the fit
        (``start``: its position, None before a range of each leader; whether it is
        consistent; the shortest recent range); the law's clock kept."""
        assert self.cfg.speed_prior is not None
        self.formation.coast(t, psi_f)
        q, consistent, nearest = start
        v_rel = start_velocity(q, consistent, self.cfg.d, self.cfg.robust_start, nearest)
        speed, heading = to_command(v_rel, psi_f, self.cfg.speed_prior)
        self._ref = (speed, heading)
        return self.inner.step(dt, speed, heading, nav.surge, nav.heading, nav.yaw_rate)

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

    def _joint_inputs(self, t: float, nav: NavSample) -> JointInputs:
        psi_f, omega = self._psi_f_and_rate(t)
        return JointInputs(surge=nav.surge, heading=nav.heading, psi_f=psi_f, omega=omega)

    def _range_estimates(self, t: float) -> list[tuple[float, float]]:
        """(z_hat [m], rate [m/s]) per leader (the first two), horizontal: the position
        estimator's."""
        return self.estimate.ranges(t)

    def tick(self, t: float) -> TickOutput:
        """Control step at ``t``: ranging schedule, estimates, mode, formation law, inner
        loops (or what the mode asks for instead); thrusters at zero while disarmed, the
        speed integrator xi frozen then (the vehicle does not move as the law asks)."""
        xi = self.formation.xi
        out = self._tick(t)
        out.cmd_vert = self._depth_tick(t)
        if not self.armed:
            self.formation.xi = xi
            self.inner.reset()
            out.cmd_port = out.cmd_stbd = out.cmd_vert = 0.0
        return out

    def _depth_tick(self, t: float) -> float:
        """The vertical thrusters' command [%] at ``t`` [s] (:class:`FollowerDepth`); a
        change of its state is logged as a row of modes.csv (``depth: ...``)."""
        nav, mode = self.nav, self.modes.mode
        if mode is Mode.IN_FORMATION:
            self._acquired = True
        if not self.depth.dives:
            return 0.0
        lost = self.modes.time_in_mode(t) if mode is Mode.LOST else 0.0
        progress = self.progress
        end = (progress is not None and progress.synced
               and progress.s(t) >= progress.path.length)
        paused = mode is Mode.HOLD or self.modes.holding(t)
        reason = self.depth.tick(t, mode, self._acquired, lost,
                                 None if nav is None else nav.depth, end, paused)
        if reason is not None:
            self._record(Transition(t, mode, mode, f"depth: {reason}"), nav)
        return self.depth.cmd

    def _tick(self, t: float) -> TickOutput:
        self._log_initial_mode(t)
        dt = 0.0 if self._t_tick is None else t - self._t_tick
        self._t_tick = t
        out = TickOutput(0.0, 0.0)
        ping = self.ranging.poll(t)
        if ping is not None:
            out.acoustic.append(Transmission(t_send=t, build=self._ping_builder(ping)))
        nav = self.nav
        if nav is None or dt <= 0.0:  # no sensors yet, or first tick: no time step to act on
            return out
        self.estimate.step(t, self._joint_inputs(t, nav))
        self._travel += abs(nav.surge) * dt
        z = self._range_estimates(t)
        psi_f = self._formation_heading(t, nav, z)
        self.psi_f_hat = psi_f
        mode = self._update_mode(t, z, nav)
        self._ref_prev, self._ref = self._ref, None
        holding = self.modes.holding(t)
        if mode in (Mode.LOST, Mode.HOLD) or holding:
            self._while_stopped(t, dt, mode)
        coast = (mode is Mode.LOST and self.cfg.modes.lost_action == "coast"
                 and self.modes.time_in_mode(t) <= self.cfg.modes.lost_hold_max)
        guard = self._guard_stops(t, nav)
        if (mode in (Mode.ABORT, Mode.HOLD) or (mode is Mode.LOST and not coast)
                or holding or guard):
            out.cmd_port, out.cmd_stbd = self._without_law(t, dt, nav, mode,
                                                           brake=holding or guard)
            return out
        start = self.estimate.start_position(t)
        if start is not None and mode is not Mode.WAITING and not math.isnan(psi_f):
            # before the robust start hands over (lost: while it coasts)
            out.cmd_port, out.cmd_stbd = self._start_motion(t, dt, nav, psi_f, start)
            return out
        if (mode is Mode.WAITING or len(z) < 2 or math.isnan(z[0][0]) or math.isnan(z[1][0])
                or math.isnan(psi_f)):
            self.inner.reset()  # wait for the first ranges: thrusters off
            return out
        stale = any(self.estimate.stale(t, i, self.cfg.stale_after)
                    for i in self.cfg.ranging.leaders[:2])
        course = psi_f + self._crab(dt, t, psi_f)
        if stale:
            v_ref, psi_ref = self.formation.coast(t, course, self._psi_f_rate(t))
        else:
            v_ref, psi_ref = self.formation.step(t, z[0][0], z[1][0], course,
                                                 self._psi_f_rate(t))
        if mode is Mode.DEGRADED and self.cfg.speed_prior is not None:
            v_ref = min(v_ref, self.cfg.modes.degraded_speed_factor * self.cfg.speed_prior)
            self._ref = (v_ref, psi_ref)
        out.cmd_port, out.cmd_stbd = self.inner.step(
            dt, v_ref, psi_ref, nav.surge, nav.heading, nav.yaw_rate
        )
        return out

    # -- modes ----------------------------------------------------------------------------
    def _mode_inputs(self, t: float, z: list[tuple[float, float]]) -> ModeInputs:
        """Range ages [s] (since the last range used, or consistent with the estimate:
        :meth:`_heard`), the joint estimator's position sigma [m] (None without it, or
        before its start) and the errors [m] of the estimated ranges ``z`` at ``t``."""
        ages: dict[int, float | None] = {}
        for i in self.cfg.ranging.leaders[:2]:
            times = [x for x in (self.estimate.t_last(i), self._t_consistent.get(i))
                     if x is not None]
            ages[i] = t - max(times) if times else None
        sigma = self.estimate.sigma()
        eps = delta = math.nan
        if len(z) >= 2:
            e = formation_errors(z[0][0], z[1][0], self.cfg.d)
            eps, delta = e.eps, e.delta
        return ModeInputs(ages, sigma, eps, delta, consistent=self.estimate.consistent)

    def _log_initial_mode(self, t: float) -> None:
        """The initial mode as the first transition (``old`` None), once, at ``t`` [s]."""
        if not self._initial_mode_logged:
            self._initial_mode_logged = True
            self._transitions.append(Transition(t, None, self.modes.mode, "initial mode"))

    def _update_mode(self, t: float, z: list[tuple[float, float]], nav: NavSample) -> Mode:
        held = self.modes.holding(t)
        tr = self.modes.update(t, self._mode_inputs(t, z))
        if tr is not None:
            self._record(tr, nav)
            if held:  # the estimate dead-reckoned a moving formation meanwhile:
                self.estimate.restart()  # start afresh
        return self.modes.mode

    def _guard_stops(self, t: float, nav: NavSample) -> bool:
        """The proximity guard (:mod:`medusa_onboard.roles.guard`) on the measured ranges
        at ``t`` [s]: True while tripped (the follower stops); a change is logged with the
        mode it happened in (a row with old = new mode in ``modes.csv``)."""
        reason = self.guard.update(t)
        if reason is not None:
            mode = self.modes.mode
            self._record(Transition(t, mode, mode, reason), nav)
        return self.guard.tripped

    def _record(self, tr: Transition, nav: NavSample | None) -> None:
        """Keep a transition for the shell; entering lost fixes hold_heading's heading (the
        last formation heading, the own one if there is none)."""
        self._transitions.append(tr)
        if tr.new is Mode.LOST:
            psi = self.psi_f_hat
            self._lost_heading = nav.heading if math.isnan(psi) and nav is not None else psi

    def _without_law(self, t: float, dt: float, nav: NavSample, mode: Mode,
                     brake: bool = False) -> tuple[float, float]:
        """Thruster commands [%] when the law does not run. Commanded hold and abort:
        off (inner loops reset). Lost: with ``lost_action = "hold_heading"`` the inner loops
        to ``lost_speed`` on the heading held since entering lost, for ``lost_hold_max``;
        then (or at once) thrusters off, gliding, until it has moved ``lost_travel_max``
        since its last range, then a stop. ``brake`` (holding in degraded, or the guard
        tripped) is a stop whatever the mode. A stop is the inner loops to speed 0 on the heading it
        has (no turn at rest): they brake to rest in about 5 s (with the thrusters off the vehicle
        glides 3 m and more from 0.5 m/s) and hold it. The formation law's clock is kept
        (:meth:`FormationController.coast`) so that its integrator resumes frozen."""
        cfg = self.cfg.modes
        self.formation.coast(t, self.psi_f_hat)
        hold = (cfg.lost_action == "hold_heading" and not math.isnan(self._lost_heading)
                and self.modes.time_in_mode(t) <= cfg.lost_hold_max)
        if mode is Mode.LOST and hold and not brake:
            speed = cfg.lost_speed
            if speed is None:
                speed = self.cfg.speed_prior if self.cfg.speed_prior is not None else 0.3
            heading = self._lost_heading
            if self.progress is not None and self.progress.synced:
                heading = self.progress.heading(t)[0]  # the plan's turns go on
            self._ref = (speed, heading)
            return self.inner.step(dt, speed, heading, nav.surge, nav.heading, nav.yaw_rate)
        if brake or (mode is Mode.LOST and self._travel >= cfg.lost_travel_max):
            if self._ref_prev is None or self._ref_prev[0] != 0.0:
                self.inner.reset()  # from the measured speed, no wound-up integrals
            self._ref = (0.0, nav.heading)
            return self.inner.step(dt, 0.0, nav.heading, nav.surge, nav.heading, nav.yaw_rate)
        self._ref = (0.0, math.nan)
        self.inner.reset()
        return 0.0, 0.0

    def _while_stopped(self, t: float, dt: float, mode: Mode) -> None:
        """Lost, hold, or holding in degraded: the formation's planned progress stands still
        once the leaders pause (they pause on either report, after ``leaders_pause_after``;
        at once when holding in degraded, which starts as they pause); lost for
        ``reacquire_after``, the joint estimator is dropped, to start again at the goal
        from the next range (its old state says nothing any more; in hold the ranges go
        on, and so does the estimate)."""
        pause = self.cfg.leaders_pause_after
        if self.progress is not None and (self.modes.holding(t) or (
                pause is not None and self.modes.time_in_mode(t) > pause)):
            self.progress.hold(dt)
        if (mode is Mode.LOST and self.estimate.restartable
                and self.modes.time_in_mode(t) > self.cfg.modes.reacquire_after):
            self.estimate.restart()

    def abort(self, t: float, reason: str) -> None:
        """External abort command at ``t`` [s]: thrusters off for good (ranging goes on)."""
        self._log_initial_mode(t)
        tr = self.modes.abort(t, reason)
        if tr is not None:
            self._record(tr, self.nav)

    def command(self, t: float, cmd: Command, value: float = math.nan) -> CommandResult:
        """Carry out an operator's command at ``t`` [s] (table of
        :mod:`medusa_onboard.roles.commands`); ``value`` is SET_D's d [m]."""
        self._log_initial_mode(t)
        mode = self.modes.mode
        if cmd is Command.ARM:
            if mode is Mode.ABORT:
                return ABORTED
            was, self.armed = self.armed, True
            return CommandResult.ok("already armed" if was else "armed")
        if cmd is Command.DISARM:
            was, self.armed = self.armed, False
            return CommandResult.ok("disarmed: thrusters at zero" if was else "already disarmed")
        if cmd is Command.ABORT:
            self.abort(t, "abort commanded")
            return CommandResult.ok("abort: thrusters off for good")
        if mode is Mode.ABORT:
            return ABORTED
        if cmd is Command.HOLD:
            tr = self.modes.hold(t, "hold commanded")
            if tr is not None:
                self._record(tr, self.nav)
            return CommandResult.ok("hold: thrusters at zero" if tr else "already in hold")
        if cmd is Command.RESUME:
            tr = self.modes.resume(t, "resume commanded")
            if tr is None:
                return CommandResult.refused(f"not in hold (mode {mode.value})")
            self._record(tr, self.nav)
            return CommandResult.ok(f"resumed: {tr.new.value}")
        if cmd is Command.START:
            if not self.modes.start():
                return CommandResult.refused("already started", retry=True)
            return CommandResult.ok("started: waiting ends at the next range")
        if cmd is Command.SET_D:
            return self.set_d(value)
        return CommandResult.refused(f"{cmd.value} is not a follower command")

    def set_config(self, cfg: FollowerConfig) -> None:
        """Tuning from now on (a parameter set; ``cfg`` validated): the formation law's
        gains and side, the modes' timeouts and the joint estimator's noises in place
        (their state kept); the inner loops rebuilt when their gains changed (their
        reference model restarts at the measured speed and heading, the integrals at 0)."""
        old, self.cfg = self.cfg, cfg
        self.formation.g = cfg.formation
        self.formation.d = cfg.d
        self.modes.cfg = cfg.modes
        self.guard.cfg = cfg.guard
        self.guard.set_side(cfg.d)
        self.estimate.set_config(cfg)
        if cfg.inner_loops != old.inner_loops:
            self.inner = InnerLoops(cfg.inner_loops, self.inner.model)

    def set_d(self, d: float) -> CommandResult:
        """The formation side ``d`` [m] for the law and the estimator, at once (bounds of
        ``FollowerConfig.d``); refused, nothing changed, when out of them."""
        try:
            cfg = with_value(self.cfg, "d", d)
        except ConfigError as e:
            return CommandResult.refused(f"d = {d}: {e.reason}")
        self.set_config(cfg)
        return CommandResult.ok(f"d = {cfg.d:g} m")

    def position_estimate(self, t: float) -> tuple[float, float, float] | None:
        """The follower's position in the formation frame at ``t`` [s] (origin at the
        leaders' midpoint, x along the formation heading, y to starboard) [m] and its
        1-sigma [m], from whichever estimator runs (:meth:`FormationEstimate.position`);
        None before it has one."""
        return self.estimate.position(t, self.cfg.d)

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

    def _psi_f_rate(self, t: float) -> float:
        """Formation turn rate [rad/s] from the heading filter (0 for the range-only source)."""
        if self.cfg.heading_source != "piggyback":
            return 0.0
        return self._psi_f_and_rate(t)[1]

    def _ping_builder(self, ping: RangePing):
        def build(t_tx: float, t_tx_modem: float | None = None) -> bytes:
            self.ranging.on_transmitted(ping.seq, t_tx, t_tx_modem)
            status = MODE_CODES[self.modes.mode]
            return self.codec.encode(dataclasses.replace(ping, status=status,
                                                         depth=self.depth_to_send()))

        return build

    def depth_to_send(self) -> float | None:
        """The depth [m, positive down] the next ping carries (its ``depth`` byte), None =
        none: not sent on the surface missions, whose pings stay byte for byte as they were
        (:meth:`FollowerDepth.depth_to_send`)."""
        return self.depth.depth_to_send()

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

    # -- telemetry ------------------------------------------------------------------------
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
