"""MAVLink commands -> the role cores' :class:`~medusa_onboard.roles.commands.Command`
(Contract 2 of issue 10), and their results -> MAV_RESULT.

| action | MAVLink command | params |
|---|---|---|
| arm / disarm | MAV_CMD_COMPONENT_ARM_DISARM (400) | p1 = 1 arm, 0 disarm |
| hold / resume | MAV_CMD_DO_PAUSE_CONTINUE (193) | p1 = 0 hold, 1 resume |
| abort | MAV_CMD_DO_FLIGHTTERMINATION (185) | p1 = 1 |
| start | MAV_CMD_MISSION_START (300) | |
| set d | MAV_CMD_MEDUSA_SET_FORMATION_SIDE (43100) | p1 = d [m] |
| hold / resume | MAV_CMD_DO_SET_MODE (176) p2, SET_MODE | custom_mode, below |

DO_SET_MODE and SET_MODE (QGroundControl's mode menu) hold with the role's hold mode as
custom_mode (follower HOLD 8, leader PAUSED 3) and resume with its resumed mode (follower
RECOVERING 6, leader FOLLOWING 2); other modes are DENIED.

Each of them must be signed with the vehicle's key. Requests that only read
(MAV_CMD_REQUEST_MESSAGE 512, MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES 520) are answered
without a signature (:mod:`.link`); every other command is UNSUPPORTED.
"""

from __future__ import annotations

import math

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.roles.commands import Command, CommandResult

ACTIONS = frozenset({
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_DO_PAUSE_CONTINUE,
    mavlink.MAV_CMD_DO_FLIGHTTERMINATION, mavlink.MAV_CMD_MISSION_START,
    mavlink.MAV_CMD_MEDUSA_SET_FORMATION_SIDE, mavlink.MAV_CMD_DO_SET_MODE,
})
"""Commands that act on the vehicle: signed with the vehicle key, or DENIED."""

SET_MODE = 11  # MAVLink message id of SET_MODE, answered by a COMMAND_ACK of that number

HOLD_MODE = {1: mavlink.MEDUSA_FOLLOWER_MODE_HOLD, 0: mavlink.MEDUSA_LEADER_MODE_PAUSED}
RESUME_MODE = {1: mavlink.MEDUSA_FOLLOWER_MODE_RECOVERING, 0: mavlink.MEDUSA_LEADER_MODE_FOLLOWING}


def to_command(command: int, p1: float, follower: bool) -> tuple[Command, float] | str:
    """The core command of a MAVLink ``command`` with param 1 ``p1`` (for DO_SET_MODE and
    SET_MODE: the custom mode), or why there is none."""
    c = mavlink
    if command == c.MAV_CMD_COMPONENT_ARM_DISARM:
        return (Command.ARM if p1 >= 0.5 else Command.DISARM), math.nan
    if command == c.MAV_CMD_DO_PAUSE_CONTINUE:
        return (Command.RESUME if p1 >= 0.5 else Command.HOLD), math.nan
    if command == c.MAV_CMD_DO_FLIGHTTERMINATION:
        if p1 >= 0.5:
            return Command.ABORT, math.nan
        return "flight termination p1 = 0 does nothing (abort is terminal)"
    if command == c.MAV_CMD_MISSION_START:
        return Command.START, math.nan
    if command == c.MAV_CMD_MEDUSA_SET_FORMATION_SIDE:
        return Command.SET_D, float(p1)
    if command in (c.MAV_CMD_DO_SET_MODE, SET_MODE):
        mode = round(p1) if math.isfinite(p1) else -1
        if mode == HOLD_MODE[follower]:
            return Command.HOLD, math.nan
        if mode == RESUME_MODE[follower]:
            return Command.RESUME, math.nan
        return f"custom mode {mode} cannot be commanded (hold {HOLD_MODE[follower]}, " \
               f"resume {RESUME_MODE[follower]})"
    return f"command {command} is not supported"


def mav_result(res: CommandResult) -> int:
    """ACCEPTED, TEMPORARILY_REJECTED (``retry``) or DENIED."""
    if res.accepted:
        return mavlink.MAV_RESULT_ACCEPTED
    return mavlink.MAV_RESULT_TEMPORARILY_REJECTED if res.retry else mavlink.MAV_RESULT_DENIED
