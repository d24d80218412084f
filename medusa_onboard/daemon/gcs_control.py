"""What a ground station may change: commands and parameters, run on the role core.

:class:`GcsControl` is the GCS link's handler (:class:`~medusa_onboard.links.gcs.GcsHandler`).
The link has checked the signature already; here a command runs at once on the core at
the vehicle clock's time (``core.command``, :mod:`medusa_onboard.roles.commands`) and a
parameter set goes through the table of :mod:`medusa_onboard.roles.params` (checked,
then the core's new config, in force at the next control frame: an accepted hold or
disarm puts the thrusters at zero in the next frame's command). Every command is logged
as a ``command`` event (t, command, value, accepted, reason); the link logs the ``param``
events and sends the STATUSTEXTs. ``on_change`` is called after every command so that
the mode changes it made are logged and shown at once, not at the next frame. ``set d``
is checked as the parameter ``FORM_D`` is (:func:`~medusa_onboard.roles.params.d_problem`:
finite, within the ranging's reach, the centre path offset by +-d/2), so the command and
the parameter refuse the same values.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

from medusa_onboard.common.clock import Clock
from medusa_onboard.daemon.logs import DAEMON_LOGGER
from medusa_onboard.daemon.role_core import Core
from medusa_onboard.guidance.paths import Path as CentrePath
from medusa_onboard.roles.commands import Command, CommandResult
from medusa_onboard.roles.params import (
    ParamResult,
    d_problem,
    param_value,
    params_for,
    set_param,
)

log = logging.getLogger(DAEMON_LOGGER)


class GcsControl:
    """Commands and parameters of ``core`` (see the module docstring); ``plan_speed``
    [m/s] is the read-only FORM_SPEED, ``centre`` the plan's centre path (d's check)."""

    def __init__(self, core: Core, clock: Clock, plan_speed: float,
                 on_change: Callable[[], None] | None = None,
                 centre: CentrePath | None = None) -> None:
        self.core = core
        self.clock = clock
        self.plan_speed = plan_speed
        self.centre = centre
        self.on_change = on_change
        self._specs = {p.id: p for p in params_for(core)}

    def command(self, cmd: Command, value: float) -> CommandResult:
        t = self.clock.now()
        why = d_problem(self.core, value, self.centre) if cmd is Command.SET_D else None
        res = self.core.command(t, cmd, value) if why is None else CommandResult.refused(why)
        log.log(logging.INFO if res.accepted else logging.WARNING, "command %s: %s",
                cmd.value, res.reason,
                extra={"event": "command", "t": t, "command": cmd.value,
                       "value": None if math.isnan(value) else value,
                       "accepted": res.accepted, "reason": res.reason})
        if self.on_change is not None:
            self.on_change()
        return res

    def param_ids(self) -> list[str]:
        return list(self._specs)

    def param_value(self, pid: str) -> float:
        return param_value(self.core, self._specs[pid], self.plan_speed)

    def param_set(self, pid: str, value: float) -> ParamResult | None:
        spec = self._specs.get(pid)
        if spec is None:
            return None
        return set_param(self.core, spec, value, self.plan_speed, self.centre)
