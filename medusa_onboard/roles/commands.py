"""Commands a ground station gives a role core, and the core's answer (pure, no I/O).

:class:`Command` is what the operator asks for; :meth:`Follower.command
<medusa_onboard.roles.follower.Follower.command>` and :meth:`Leader.command
<medusa_onboard.roles.leader.Leader.command>` carry it out at once (at vehicle time ``t``)
and answer with a :class:`CommandResult`: accepted, or refused with the reason, and whether
the refusal is for now only (``retry``: MAVLink's TEMPORARILY_REJECTED) or for good
(DENIED). The MAVLink side (COMMAND_LONG ids, COMMAND_ACK) is
:mod:`medusa_onboard.links.gcs.commands`.

- ``ARM`` / ``DISARM``: disarmed, the thrusters are at zero whatever the mode (ranging
  goes on); both roles.
- ``HOLD``: follower mode ``hold`` (thrusters zero, ranging goes on); leader ``paused`` on
  its path, reason "hold commanded".
- ``RESUME``: follower ``hold`` -> ``recovering`` (``waiting`` if no range was used yet);
  leader: the commanded hold released.
- ``ABORT``: ``abort`` in both roles: terminal, thrusters off.
- ``START``: leaves ``waiting`` (``start_on_command``; a leader once it has a fix); refused
  for now (``retry``) when already started.
- ``SET_D``: the formation side d [m]: in the follower's law and estimator, in the
  leaders' path offsets from the centre path (+-d/2).

A command repeated (hold while held, arm while armed) is accepted and changes nothing, so a
ground station that lost the first answer can send it again. Every command after ``abort``
is refused (terminal), except ``DISARM`` and ``ABORT`` itself.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class Command(enum.Enum):
    """An operator's command; the value is what the logs carry."""

    ARM = "arm"
    DISARM = "disarm"
    HOLD = "hold"
    RESUME = "resume"
    ABORT = "abort"
    START = "start"
    SET_D = "set_d"  # value: the formation side d [m]


@dataclass(frozen=True)
class CommandResult:
    """A core's answer to a command: ``accepted``, ``reason`` (for the log and the
    STATUSTEXT), and for a refusal whether it may be accepted later (``retry``)."""

    accepted: bool
    reason: str
    retry: bool = False

    @staticmethod
    def ok(reason: str) -> CommandResult:
        return CommandResult(True, reason)

    @staticmethod
    def refused(reason: str, retry: bool = False) -> CommandResult:
        return CommandResult(False, reason, retry)


ABORTED = CommandResult.refused("aborted: terminal, only disarm is accepted")
