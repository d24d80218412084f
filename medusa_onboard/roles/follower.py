"""The follower's role core: ranging master, estimators, formation law, inner loops.

Ranging: ``ranging.scheme`` "tdma" is the RangingMaster of its slots of the fleet's shared
schedule (``TdmaScheme``), "broadcast" and "owtt" :class:`~medusa_onboard.roles.
follower_ranging.SchemeRanging`; owtt's leader frames give
one-way pseudo-ranges to the ``owtt`` estimator and their headings to the heading filter.

Data flow (paper Fig. 3): acoustic replies -> ranging (TDMA, two-way ranges) -> outlier
filter -> hybrid range filters (continuous z2_hat, z3_hat) and heading filter on the
piggybacked headings (psi_f_hat) -> formation law (v_ref, psi_ref) -> inner loops ->
thruster commands.

Modes (:mod:`medusa_onboard.roles.modes`, ``modes`` in the config): updated every tick after
the estimates; ``waiting`` keeps the thrusters off, ``degraded`` caps the law's speed
reference, ``lost`` goes on a while on dead reckoning (or on the formation heading at a
safe speed), then stops (or stops at once), ``abort`` stops for good; the transitions are
drained by the shell (:meth:`Follower.drain_transitions`). Every ping carries the mode
(its status field) to the leaders. With ``leaders_pause_after`` (the plan sets it when the
leaders pause while the follower is lost) the path progress holds still while the follower
has been lost longer than that; lost for ``reacquire_after`` the joint estimator starts
afresh from the next range.

Its parts: the configuration and its switches (:mod:`~medusa_onboard.roles.follower_config`),
the position estimators behind one interface (:mod:`~medusa_onboard.roles.estimate`), the
vertical (:mod:`~medusa_onboard.roles.follower_depth`), the formation heading and crab angle
(:mod:`~medusa_onboard.roles.follower_heading`), the operator's commands and parameter sets
(:mod:`~medusa_onboard.roles.follower_commands`), and what it tells the shell and the ground
station (:mod:`~medusa_onboard.roles.follower_telemetry`).
"""

from __future__ import annotations

import dataclasses
import math

from medusa_onboard.acoustics.messages import AcousticCodec, LeaderFrame, RangePing, RangeReply
from medusa_onboard.acoustics.ranging import RangeMeasurement, RangingMaster
from medusa_onboard.acoustics.schemes import TdmaScheme
from medusa_onboard.control.formation import FormationController, formation_errors
from medusa_onboard.control.inner_loops import InnerLoops
from medusa_onboard.control.vehicle_model import VehicleModel
from medusa_onboard.estimation.joint import JointInputs
from medusa_onboard.estimation.range_filter import HybridCVFilter
from medusa_onboard.estimation.start_motion import start_velocity, to_command
from medusa_onboard.guidance.path_progress import PathProgress
from medusa_onboard.guidance.paths import Path
from medusa_onboard.roles.core_io import NavSample, TickOutput, Transmission
from medusa_onboard.roles.estimate import FormationEstimate, Vertical
from medusa_onboard.roles.estimate_joint import JointEstimate
from medusa_onboard.roles.estimate_owtt import OwttEstimate
from medusa_onboard.roles.estimate_ranges import RangeFiltersEstimate
from medusa_onboard.roles.follower_commands import FollowerCommands
from medusa_onboard.roles.follower_config import FollowerConfig
from medusa_onboard.roles.follower_depth import FollowerDepth
from medusa_onboard.roles.follower_frames import FollowerFrames
from medusa_onboard.roles.follower_heading import FollowerHeading
from medusa_onboard.roles.follower_ranging import SchemeRanging
from medusa_onboard.roles.follower_telemetry import FollowerTelemetry, RangeEvent
from medusa_onboard.roles.guard import RangeGuard
from medusa_onboard.roles.modes import MODE_CODES, FollowerModes, Mode, ModeInputs, Transition


class Follower(FollowerHeading, FollowerCommands, FollowerTelemetry, FollowerFrames):
    """Deterministic follower core; see :mod:`medusa_onboard.roles.core_io` for the interface."""

    def __init__(
        self, cfg: FollowerConfig, model: VehicleModel | None = None, path: Path | None = None,
        ping_lead: float = 0.0,
    ) -> None:
        """``path``: the formation's centre path (needed by ``formation_heading = "path"``);
        ``ping_lead`` [s]: how long before its slot a ping is asked for, the modem's need
        (``ModemConfigBase.ping_lead``: 0 but for a modem-clock EvoLogics)."""
        self.cfg = cfg
        model = model or VehicleModel()
        self.codec = AcousticCodec(cfg.sysid, known_systems=cfg.ranging.leaders)
        self.ranging: RangingMaster | SchemeRanging = (
            TdmaScheme(cfg.ranging, cfg.followers, cfg.sysid, lead=ping_lead).master
            if cfg.ranging.scheme == "tdma" else
            SchemeRanging(cfg.ranging, cfg.followers, cfg.sysid, lead=ping_lead))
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
        self.formation = FormationController(cfg.formation, cfg.d, cfg.slot_target)
        if cfg.use_speed_prior and cfg.speed_prior is not None:
            self.formation.xi = cfg.speed_prior
        self.inner = InnerLoops(cfg.inner_loops, model)
        self.nav: NavSample | None = None
        self._t_tick: float | None = None
        self.last_ranges: dict[int, RangeMeasurement] = {}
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
        if isinstance(self.ranging, SchemeRanging):  # owtt dates frames on GNSS time
            self.ranging.set_clock(nav.common_offset)

    def on_packet(self, t: float, t_rx: float, packet: bytes,
                  t_rx_modem: float | None = None) -> list[Transmission]:
        """A packet delivered at ``t`` whose reception started at ``t_rx`` [s, vehicle
        clock] (``t_rx_modem`` [s] on the modem's own clock, if it has one)."""
        for msg in self.codec.decode(packet):
            if isinstance(msg, RangeReply):
                m = self.ranging.on_reply(t_rx, msg, t_rx_modem)
                if m is not None:
                    self._fuse(t, m)
            elif isinstance(msg, LeaderFrame) and isinstance(self.ranging, SchemeRanging):
                pr = self.ranging.on_frame(t_rx, msg)
                if pr is not None:
                    self._fuse_one_way(t, pr, msg)
        return []

    @staticmethod
    def _new_estimate(cfg: FollowerConfig) -> FormationEstimate:
        """The position estimator the config names (``estimator``)."""
        if cfg.estimator == "owtt":
            assert cfg.speed_prior is not None  # the config's validator
            return OwttEstimate(cfg.owtt.model_copy(
                update={"sound_speed": cfg.ranging.sound_speed}), cfg.d, cfg.speed_prior,
                cfg.ranging.leaders, cfg.slot)
        if cfg.estimator == "joint":
            assert cfg.speed_prior is not None  # the config's validator
            return JointEstimate(cfg.joint, cfg.robust_start, cfg.d, cfg.speed_prior,
                                 cfg.ranging.leaders, cfg.goal)
        return RangeFiltersEstimate(cfg.range_filter, cfg.outlier, cfg.ranging.leaders,
                                    cfg.latency_compensation, cfg.depth.slant_projection)

    def _fuse(self, t: float, m: RangeMeasurement) -> None:
        """A range available at ``t`` [s]: the guard, the piggybacked crab angle, the
        heading filter (the heading at the reply's transmission with
        ``latency_compensation``), then the position estimator (with the range's vertical
        offset, and the dead reckoning's inputs on that heading)."""
        late = self.estimate.out_of_order
        if not self._piggyback(t, m):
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
        cfg = self.cfg
        v_rel = start_velocity(q, consistent, cfg.d, cfg.robust_start, nearest, cfg.goal)
        speed, heading = to_command(v_rel, psi_f, self.cfg.speed_prior)
        self._ref = (speed, heading)
        return self.inner.step(dt, speed, heading, nav.surge, nav.heading, nav.yaw_rate)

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
            out.acoustic.append(Transmission(t_send=self.ranging.send_time(t),
                                             build=self._ping_builder(ping)))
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
            e = formation_errors(z[0][0], z[1][0], self.cfg.d, self.cfg.slot_target)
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


