"""The follower's operator commands and parameter sets (:class:`FollowerCommands`, a part
of :class:`~medusa_onboard.roles.follower.Follower`).

Commands (:mod:`medusa_onboard.roles.commands`, :meth:`Follower.command`): arm / disarm
(disarmed: thrusters at zero whatever the mode), hold / resume (mode ``hold``), abort,
start (``start_on_command``), set d (the formation law's and the estimator's side).
"""

from __future__ import annotations

import math

from medusa_onboard.common.config import ConfigError
from medusa_onboard.control.formation import FormationController
from medusa_onboard.control.inner_loops import InnerLoops
from medusa_onboard.roles.commands import ABORTED, Command, CommandResult
from medusa_onboard.roles.core_io import NavSample
from medusa_onboard.roles.estimate import FormationEstimate
from medusa_onboard.roles.follower_config import FollowerConfig
from medusa_onboard.roles.guard import RangeGuard
from medusa_onboard.roles.modes import FollowerModes, Mode


class FollowerCommands:
    """Commands and parameter sets on the state :class:`~medusa_onboard.roles.follower.
    Follower` keeps (the attributes below; it logs a mode change with ``_record`` and the
    initial mode with ``_log_initial_mode``)."""

    cfg: FollowerConfig
    estimate: FormationEstimate
    formation: FormationController
    inner: InnerLoops
    modes: FollowerModes
    guard: RangeGuard
    nav: NavSample | None
    armed: bool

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
        self.formation.slot = cfg.slot_target
        self.modes.cfg = cfg.modes
        self.guard.cfg = cfg.guard
        self.guard.set_side(cfg.d)
        self.estimate.set_config(cfg)
        if cfg.inner_loops != old.inner_loops:
            self.inner = InnerLoops(cfg.inner_loops, self.inner.model)

    def set_d(self, d: float) -> CommandResult:
        """The formation side ``d`` [m] for the law and the estimator, at once (bounds of
        ``FollowerConfig.d``; a slot's ranges scale with it, :meth:`FollowerConfig.
        with_side`); refused, nothing changed, when out of them."""
        try:
            cfg = self.cfg.with_side(d)
        except ConfigError as e:
            return CommandResult.refused(f"d = {d}: {e.reason}")
        self.set_config(cfg)
        return CommandResult.ok(f"d = {cfg.d:g} m")
