"""The leaders' role core: path following, coordination, ranging responder, inner loops.

Each leader follows the centre path offset by ``lateral`` [m] (-d/2 for leader 2 on the
port side, +d/2 for leader 3 to starboard) with integral line-of-sight guidance, at the
surge reference ``(v_d + v_c) * speed_scale`` where ``v_c`` is the coordination correction
on the centre-path parameter gamma (shared with the other leader over the surface radio)
and ``speed_scale`` keeps both abreast on the turns (with ``speed_over_ground``, the speed
through the water that makes that the speed over ground in the estimated current, so the
formation keeps its planned schedule in a current along the path). It answers the
follower's range pings after the fixed turnaround with a heading in one byte: its own
compass heading (the paper,
``piggyback = "heading"``), or the tangent heading of its path at its along-path point
(``piggyback = "path"``): the formation heading by construction, without the vehicle's yaw
oscillation about the path and without its crab angle in a current. With ``"path"`` the
reply also carries that crab angle (``RangeReply.crab``, 0.25 deg steps; the paper's
``"heading"`` sends 0, which costs no byte): the heading minus the path's tangent that the
leader needs at its surge reference in the current it measures (GNSS velocity minus its
velocity through the water, low-passed in NED over ``crab_time_constant``, held while the
leader is on a turn of its path, where its unmeasured sway would read as current;
:mod:`medusa_onboard.estimation.current`). Measured against heading minus tangent
low-passed over the same 30-60 s, which lags the crab's change along a turn by up to
10-15 deg, and against the ILOS integral, which also holds the turns' heading-loop lag:
benchmarks/README.md, "Formation robustness".

Modes (:class:`~medusa_onboard.roles.leader_modes.LeaderModes`): waiting for a fix, following,
paused, done. Every ping heard from the follower (to either leader) tells its mode; with
``pause_when_follower_lost`` the leader holds on its path (surge reference 0 on the path's
heading, the coordination's planned speed 0) once the follower has reported lost or abort
for ``pause_after_lost`` s (when it stops), or degraded for ``pause_after_degraded`` s (one
leader unheard: it holds still), or after ``follower_silent_after`` s without a ping of
it, and goes on when the follower is heard in another mode. The two leaders pause
together or not at all: each sends its vote on every coordination message (forced out when
it changes) and pauses only while the other votes too, or has not been heard for
``partner_vote_timeout`` s.
:attr:`Leader.heard` keeps each follower of ``followers`` (the fleet) apart
(:mod:`~medusa_onboard.roles.leader_followers`): any one lost pauses (the vote).
:attr:`Leader.follower_code` and :attr:`Leader.follower_heard` carry the first submerged
follower's mode to the shore (the leader's telemetry), :attr:`Leader.follower_depth` and
:attr:`Leader.follower_depth_heard` its depth, the last one a ping of it carried (kept when
later pings carry none: their time tells its age).

Clock: the vehicle clock and the common clock are each read through a
:class:`~medusa_onboard.roles.clock_steps.SteadyClock`: a step of either (a resync) is
absorbed, so the core's time and its coordination stamps go on without it, and logged as
a row of the mode log (old = new mode, reason "vehicle clock stepped +30.0 s: ...").

Time: the core runs on the vehicle clock (``t``), except the coordination, which runs on the
common clock the leaders share, ``t + nav.common_offset`` (the same in SITL; GNSS time on
hardware, see :class:`~medusa_onboard.roles.core_io.NavSample`): its broadcasts are stamped
and its neighbours' predicted in it. While ``common_offset`` is ``None`` (no GNSS time yet)
the leader follows its path at ``v_d``, sends nothing and uses no neighbour's stamp.

Commands (:mod:`medusa_onboard.roles.commands`, :meth:`Leader.command`): arm / disarm
(disarmed: thrusters at zero whatever the mode), hold (``paused``, reason "hold
commanded", released only by resume), abort (terminal, thrusters off, no more
broadcasts), start (``start_on_command``), set d (its path's offset from the centre path,
+-d/2, at once).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Literal

from pydantic import Field

from medusa_onboard.acoustics.messages import AcousticCodec, LeaderFrame, RangePing, RangeReply
from medusa_onboard.acoustics.ranging import ScheduledReply
from medusa_onboard.acoustics.scheme_config import RangingPlan
from medusa_onboard.common.config import Model
from medusa_onboard.control.inner_loops import InnerLoopGains, InnerLoops
from medusa_onboard.control.vehicle_model import VehicleModel
from medusa_onboard.estimation.current import CurrentEstimator, crab_angle, surge_for
from medusa_onboard.guidance.coordination import CoordinationGains, Coordinator
from medusa_onboard.guidance.path_following import PathFollower, PathFollowingGains
from medusa_onboard.guidance.paths import Path
from medusa_onboard.roles.clock_steps import SteadyClock
from medusa_onboard.roles.commands import ABORTED, Command, CommandResult
from medusa_onboard.roles.core_io import NavSample, RadioMessage, TickOutput, Transmission
from medusa_onboard.roles.leader_followers import HeardFollowers
from medusa_onboard.roles.leader_modes import LeaderMode, LeaderModeInputs, LeaderModes
from medusa_onboard.roles.leader_ranging import LeaderRanging
from medusa_onboard.roles.modes import Transition

PAUSED_REST = 0.05
"""[m/s] a paused leader whose surge and surge reference are both under this is at rest:
its thrusters go off (2.5 sigma of the simulated speed sensor's noise, 0.02 m/s)."""


class LeaderCoreConfig(Model):
    followers: tuple[int, ...] = Field((1,), min_length=1, description="who may ping us")
    u_max: float = Field(0.7, gt=0, description="surge reference limit [m/s] (DSOR: 0.7)")
    piggyback: Literal["heading", "path"] = Field(
        "heading",
        description="heading sent on each range reply: 'heading' = own compass heading (the "
        "paper), 'path' = the path's tangent heading at the leader's along-path point, and "
        "the crab angle",
    )
    speed_over_ground: bool = Field(
        False,
        description="track the centre-path speed over ground: surge reference "
        "sqrt((v - c_along)^2 + c_perp^2) from the estimated current, so that the formation "
        "keeps the plan's schedule in a current along its path (the follower's path "
        "progress assumes it); false = the speed through the water (the paper)",
    )
    crab_time_constant: float = Field(
        60.0, gt=0,
        description="time constant [s] of the low-pass (in NED; two first-order stages of "
        "half of it) of the current "
        "the crab angle (piggyback 'path') and speed_over_ground are computed from: a "
        "steady current's estimate "
        "from 10 Hz GNSS differences settles to about 0.5 deg of crab in 60 s",
    )
    pause_when_follower_lost: bool = Field(
        True, description="hold on the path while the follower is lost (reported on its "
        "pings, or silent for follower_silent_after)",
    )
    pause_after_lost: float = Field(
        15.0, ge=0, description="pause once the follower has reported lost this long [s] "
        "(the follower's modes.lost_hold_max: it stops then)",
    )
    pause_after_degraded: float | None = Field(
        10.0, ge=0, description="pause once the follower has reported degraded (one leader "
        "unheard) this long [s]; the follower holds still then (the plan tells it); none = "
        "never: one leader's ranges steer it, and its estimate drifts along the other's "
        "direction (20 m in 3 minutes, benchmarks/README.md)",
    )
    follower_silent_after: float = Field(
        30.0, gt=0, description="no ping of the follower heard for this long counts as "
        "lost [s] (seven ping periods: a ping is a single frame, heard by both leaders)",
    )
    partner_vote_timeout: float = Field(
        25.0, gt=0, description="the other leader's pause vote counts while its last "
        "coordination message is younger than this [s, common clock]; older, or never "
        "heard, this leader decides alone (two coordination refresh periods of 10 s and "
        "the radio's latency)",
    )
    start_on_command: bool = Field(
        False, description="stay in waiting until the ground station's start command "
        "(false: leave it at the first position fix)",
    )
    ranging: RangingPlan = RangingPlan()
    path_following: PathFollowingGains = PathFollowingGains()
    coordination: CoordinationGains = CoordinationGains(k=0.1, c0=0.25)
    inner_loops: InnerLoopGains = InnerLoopGains()


class Leader:
    """Deterministic leader core; see :mod:`medusa_onboard.roles.core_io` for the interface."""

    def __init__(
        self,
        cfg: LeaderCoreConfig,
        sysid: int,
        centre: Path,
        lateral: float,
        v_d: float,
        neighbours: Sequence[int],
        model: VehicleModel | None = None,
    ) -> None:
        self.cfg = cfg
        self.sysid = sysid
        self.v_d = v_d
        self.centre = centre
        self.side = (lateral > 0) - (lateral < 0)  # -1 port, +1 starboard, 0 on the centre
        self.path = centre.offset(lateral) if lateral else centre
        self.follower_pf = PathFollower(self.path, cfg.path_following)
        self.coordinator = Coordinator(sysid, neighbours, cfg.coordination, v_d)
        self.responder = LeaderRanging(cfg.ranging, sysid, cfg.followers)  # ranging.scheme
        self.codec = AcousticCodec(sysid, known_systems=(*cfg.followers, *neighbours))
        self.inner = InnerLoops(cfg.inner_loops, model or VehicleModel())
        self.nav: NavSample | None = None
        self.done = False
        self.gamma = 0.0  # centre-path parameter [m]
        self.v_c = 0.0
        self.cross_track = 0.0
        self.gamma_own: float | None = None  # arc length of the closest point of own path [m]
        self.current = CurrentEstimator(cfg.crab_time_constant)  # water current [m/s, NED]
        self.u_ref = v_d  # last surge reference [m/s]
        self._t_tick: float | None = None
        self.modes = LeaderModes(cfg.pause_when_follower_lost, cfg.pause_after_lost,
                                 cfg.follower_silent_after, started=not cfg.start_on_command,
                                 pause_after_degraded=cfg.pause_after_degraded)
        self.armed = True  # disarmed: thrusters at zero whatever the mode
        self._transitions: list[Transition] = []
        self.heard = HeardFollowers(cfg.followers)  # each follower's pings, by id
        self._votes: dict[int, tuple[bool, float]] = {}  # leader -> (pause vote, stamp [s])
        self.clock = SteadyClock()  # the vehicle clock, steps absorbed
        self.common_clock = SteadyClock()  # the common clock (t + common_offset), likewise

    def _read_clock(self, t_raw: float) -> float:
        """Core time [s] of a vehicle-clock reading; a step is absorbed and logged."""
        steps = self.clock.steps
        t = self.clock.read(t_raw)
        if self.clock.steps != steps:
            self._clock_stepped(t, "vehicle", self.clock.last_step)
        return t

    def _clock_stepped(self, t: float, which: str, step: float) -> None:
        mode = self.modes.mode
        self._transitions.append(Transition(
            t, mode, mode, f"{which} clock stepped {step:+.1f} s: absorbed, time goes on"))

    def on_sensors(self, nav: NavSample) -> None:
        """A sample on the vehicle clock; kept on the core's (steps absorbed, the common
        offset as sampled: :meth:`_tick` reads the common clock from the raw time)."""
        t = self._read_clock(nav.t)
        self.nav = nav if t == nav.t else dataclasses.replace(nav, t=t)  # frozen: shareable

    def on_packet(self, t: float, t_rx: float, packet: bytes,
                  t_rx_modem: float | None = None) -> list[Transmission]:
        """A packet delivered at ``t`` whose reception started at ``t_rx`` [s, vehicle
        clock] (``t_rx_modem`` [s] on the modem's own clock, if it has one); the replies it
        schedules are on the vehicle clock too, and on the modem's when it has one."""
        t = self._read_clock(t)
        t_rx = self.clock.core(t_rx)
        out = []
        for msg in self.codec.decode(packet):
            if isinstance(msg, RangePing):
                self.heard.on_ping(t, msg)
                sched = self.responder.on_ping(t_rx, msg, t_rx_modem)
                if sched is not None:
                    out.append(Transmission(self.clock.raw(sched.t_send),
                                            self._reply_builder(sched), sched.t_send_modem))
        return out

    def _reply_builder(self, sched: ScheduledReply):
        def build(t_tx: float, t_tx_modem: float | None = None) -> bytes:
            late = sched.lateness(self.clock.core(t_tx), t_tx_modem)
            return self.codec.encode(
                RangeReply(src=self.sysid, target=sched.target, seq=sched.seq,
                           heading=self._piggyback_heading(), crab=self.crab(), late=late)
            )

        return build

    def _frame_builder(self, n: int):
        def build(t_tx: float, t_tx_modem: float | None = None) -> bytes:
            return self.codec.encode(LeaderFrame(self.sysid, n, self._piggyback_heading(),
                                                 self.gamma, self.crab()))

        return build

    def _piggyback_heading(self) -> float:
        """The heading [rad] a range reply carries now (see ``piggyback``)."""
        if self.cfg.piggyback == "path" and self.gamma_own is not None:
            return self.path.heading(self.gamma_own)
        return self.nav.heading if self.nav is not None else 0.0

    def crab(self) -> float:
        """The crab angle [rad, + = clockwise] a range reply carries now: with ``piggyback =
        "path"``, the heading minus its path's tangent at its along-path point that holds
        the path in the estimated current at the speed through the water that makes the
        planned formation speed over ground (the follower's speed: not the leader's own
        surge reference, which is 0 while it pauses and would make any current across a
        crab of 90 deg); 0 with ``"heading"`` (the compass heading has it already) or
        before an estimate."""
        c = self.current.current
        if self.cfg.piggyback != "path" or self.gamma_own is None or c is None:
            return 0.0
        chi = self.path.heading(self.gamma_own)
        return crab_angle(c, chi, surge_for(c, chi, self.v_d))

    def on_radio(self, msg: RadioMessage) -> None:
        if self.coordinator.on_broadcast(msg.t, msg.src, msg.gamma):
            self._votes[msg.src] = (msg.pause_vote, msg.t)  # the message the law holds

    def _common_time(self, t: float, t_raw: float) -> float | None:
        """The common clock [s] at the tick (None before GNSS time): the raw vehicle time
        plus the sampled offset, its own steps absorbed. On hardware the offset follows a
        vehicle-clock step (UTC does not step), so nothing is absorbed there; in SITL's
        ``clock_jump`` it steps with the vehicle clock and is absorbed like it."""
        nav = self.nav
        if nav is None or nav.common_offset is None:
            return None
        c = self.common_clock
        steps = c.steps
        t_common = c.read(t_raw + nav.common_offset)
        if c.steps != steps:
            self._clock_stepped(t, "common", c.last_step)
        return t_common

    def partner_vote(self, t_common: float | None) -> bool | None:
        """The other leaders' pause vote at ``t_common`` [s, common clock]: True when every
        one heard within ``partner_vote_timeout`` votes, False when one of them does not,
        None when none was heard that recently (or no common time yet)."""
        if t_common is None:
            return None
        fresh = [v for v, ts in self._votes.values()
                 if abs(t_common - ts) <= self.cfg.partner_vote_timeout]
        return all(fresh) if fresh else None

    @property
    def follower_code(self) -> int:
        """The first follower's last reported mode (MEDUSA_FOLLOWER_MODE; 0 = none yet)."""
        return self.heard.first.code

    @property
    def follower_heard(self) -> float | None:
        """When a ping of the first follower was last heard [s]."""
        return self.heard.first.heard

    @property
    def follower_depth(self) -> float | None:
        """The first follower's last depth heard on a ping [m, down]."""
        return self.heard.first.depth

    @property
    def follower_depth_heard(self) -> float | None:
        """When that ping was heard [s]."""
        return self.heard.first.depth_heard

    def _update_mode(self, t: float, has_fix: bool, t_common: float | None = None) -> LeaderMode:
        fleet = self.heard.reports(t)
        first = fleet[0]
        tr = self.modes.update(t, LeaderModeInputs(has_fix, self.done, first.code, first.age,
                                                   self.partner_vote(t_common), fleet))
        if tr is not None:
            self._transitions.append(tr)
        return self.modes.mode

    def drain_transitions(self) -> list[Transition]:
        """Mode transitions since the last call (for the shell's logs)."""
        tr, self._transitions = self._transitions, []
        return tr

    def command(self, t: float, cmd: Command, value: float = math.nan) -> CommandResult:
        """Carry out an operator's command at ``t`` [s] (table of
        :mod:`medusa_onboard.roles.commands`); ``value`` is SET_D's d [m]."""
        modes = self.modes
        aborted = modes.mode is LeaderMode.ABORT
        if cmd is Command.DISARM:
            was, self.armed = self.armed, False
            return CommandResult.ok("disarmed: thrusters at zero" if was else "already disarmed")
        if cmd is Command.ABORT:
            self._keep(modes.abort(t, "abort commanded"))
            return CommandResult.ok("abort: thrusters off for good")
        if aborted:
            return ABORTED
        if cmd is Command.ARM:
            was, self.armed = self.armed, True
            return CommandResult.ok("already armed" if was else "armed")
        if cmd is Command.HOLD:
            if modes.mode is LeaderMode.DONE:
                return CommandResult.refused("done: at the end of the path")
            self._keep(modes.hold(t))
            return CommandResult.ok(f"hold: {modes.mode.value} until resume")
        if cmd is Command.RESUME:
            if not modes.held:
                return CommandResult.refused(f"no hold commanded (mode {modes.mode.value})")
            self._keep(modes.resume(t, "resume commanded"))
            return CommandResult.ok(f"resumed: {modes.mode.value}")
        if cmd is Command.START:
            if modes.started:
                return CommandResult.refused("already started", retry=True)
            modes.started = True
            return CommandResult.ok("started: following from the next fix")
        if cmd is Command.SET_D:
            return self.set_d(value)
        return CommandResult.refused(f"{cmd.value} is not a leader command")

    def _keep(self, tr: Transition | None) -> None:
        if tr is not None:
            self._transitions.append(tr)

    def set_d(self, d: float) -> CommandResult:
        """The formation side ``d`` [m]: this leader's path is the centre path offset by
        +-d/2 from now on, its along-path point carried over (:meth:`PathFollower.
        switch_path`); refused, nothing changed, unless 0 < d < inf (the bound of
        ``FollowerConfig.d``) and the centre path can be offset that far (no turn tighter
        than d/2)."""
        if not 0.0 < d < math.inf:
            return CommandResult.refused(f"d = {d}: must be a finite number > 0 m")
        if self.side == 0:
            return CommandResult.ok("on the centre path: d changes nothing here")
        try:
            path = self.centre.offset(self.side * 0.5 * d)
        except ValueError as e:
            return CommandResult.refused(f"d = {d:g} m: {e}")
        self.path = path
        self.follower_pf.switch_path(path)
        return CommandResult.ok(f"d = {d:g} m")

    @property
    def d(self) -> float:
        """The formation side [m]: twice this leader's offset from the centre path."""
        return 2.0 * abs(self.path.lateral)

    def set_config(self, cfg: LeaderCoreConfig) -> None:
        """Tuning from now on (a parameter set; ``cfg`` validated): path following,
        coordination and the modes' timeouts in place (their state kept); the inner loops
        rebuilt when their gains changed (reference model restarted at the measured speed
        and heading, integrals at 0)."""
        old, self.cfg = self.cfg, cfg
        self.follower_pf.set_gains(cfg.path_following)
        self.coordinator.set_gains(cfg.coordination)
        self.modes.pause = cfg.pause_when_follower_lost
        self.modes.pause_after = cfg.pause_after_lost
        self.modes.silent_after = cfg.follower_silent_after
        self.modes.pause_after_degraded = cfg.pause_after_degraded
        if cfg.inner_loops != old.inner_loops:
            self.inner = InnerLoops(cfg.inner_loops, self.inner.model)

    def tick(self, t: float) -> TickOutput:
        """Control step at ``t`` [s, vehicle clock]; thrusters at zero while disarmed."""
        t_raw, t = t, self._read_clock(t)
        out = self._tick(t, t_raw)
        if self.modes.mode is not LeaderMode.ABORT and self.nav is not None:  # owtt's frames
            for n, t_send in self.responder.due_frames(t_raw, self.nav.common_offset):
                out.acoustic.append(Transmission(t_send, self._frame_builder(n)))
        if not self.armed:
            self.inner.reset()
            out.cmd_port = out.cmd_stbd = 0.0
        return out

    def _tick(self, t: float, t_raw: float) -> TickOutput:
        dt = 0.0 if self._t_tick is None else t - self._t_tick
        self._t_tick = t
        out = TickOutput(0.0, 0.0)
        nav = self.nav
        has_fix = nav is not None and nav.x is not None and nav.y is not None
        t_common = self._common_time(t, t_raw)
        vote = self.modes.vote
        mode = self._update_mode(t, has_fix, t_common)
        if (not has_fix or self.done or dt <= 0.0
                or mode in (LeaderMode.WAITING, LeaderMode.ABORT)):
            self.inner.reset()
            return out
        assert nav is not None and nav.x is not None and nav.y is not None
        paused = mode is LeaderMode.PAUSED
        self.coordinator.v_d = 0.0 if paused else self.v_d
        pf = self.follower_pf.step(t, nav.x, nav.y, nav.heading, nav.surge)
        turning = abs(self.path.curvature(pf.gamma)) > 0.0  # sway would read as current
        self.current.update(nav.t, nav.x, nav.y, nav.heading, nav.surge, hold=turning)
        self.gamma = pf.gamma_base
        self.gamma_own = pf.gamma
        self.cross_track = pf.cross_track
        # coordination on the common clock; before it is known: none, the path at v_d
        self.v_c = 0.0
        if t_common is not None:
            self.v_c, broadcast = self.coordinator.step(t_common, self.gamma,
                                                        force=self.modes.vote != vote)
            if broadcast:
                out.radio.append(RadioMessage(src=self.sysid, gamma=self.gamma, t=t_common,
                                              pause_vote=self.modes.vote))
        if pf.done:
            self.done = True
            self._update_mode(t, has_fix)
            self.inner.reset()
            return out
        v_d = 0.0 if paused else self.v_d
        v = (v_d + self.v_c) * pf.speed_scale  # along own path [m/s]
        c = self.current.current
        if self.cfg.speed_over_ground and c is not None and not paused:
            v = surge_for(c, self.path.heading(pf.gamma), v)
        self.u_ref = min(self.cfg.u_max, max(0.0, v))
        if paused and self.u_ref < PAUSED_REST and abs(nav.surge) < PAUSED_REST:
            self.inner.reset()  # at rest: thrusters off (a speed loop at 0 creeps on
            return out          # the noise it cannot push back: 0.01 m/s, 6 m in 800 s)
        out.cmd_port, out.cmd_stbd = self.inner.step(
            dt, self.u_ref, pf.psi_ref, nav.surge, nav.heading, nav.yaw_rate
        )
        return out
