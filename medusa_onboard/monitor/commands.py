"""The commands the ground station sends (Contract 2 of issue 10), signed per vehicle.

Every command is a COMMAND_LONG to component 1 of one vehicle, MAVLink 2 signed with that
vehicle's key (``DIR/vehicle-N.key``, :func:`~medusa_onboard.links.signing.vehicle_key_path`);
the vehicle answers one COMMAND_ACK (shown by :class:`~medusa_onboard.monitor.fleet.FleetModel`).
Without a key for a vehicle its commands are unavailable, and :meth:`CommandSigner.encode`
says why. Each monitor signs on its own link id (``--link-id``, default a random one in
1..255 at each start), so two monitors on the same key are two streams to the vehicle,
each with its own last timestamp: one whose clock is wrong cannot make the vehicle refuse
the other's commands. With ``--state-dir`` the last timestamp of each (link id, vehicle)
is kept there (``monitor-linkL.vehicle-N.tx-signing.json``) for a fixed link id on a clock
that may go back.

| action | MAV_CMD | param1 |
| arm / disarm | COMPONENT_ARM_DISARM (400) | 1 / 0 |
| hold / resume | DO_PAUSE_CONTINUE (193) | 0 / 1 |
| abort | DO_FLIGHTTERMINATION (185) | 1 |
| start | MISSION_START (300) | - |
| set_d | MEDUSA_SET_FORMATION_SIDE (43100, the dialect) | d [m] |
"""

from __future__ import annotations

import math
import secrets
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.signing import (
    read_key_file,
    save_tx_timestamp,
    setup_signing,
    vehicle_key_path,
)
from medusa_onboard.links.vehicle.base import pack

GCS_SYSID = 255  # the usual ground station system id
GCS_COMPID = mavlink.MAV_COMP_ID_MISSIONPLANNER  # 190
VEHICLE_COMPID = 1
SIGNING_EPOCH = 1420070400.0
"""2015-01-01 00:00 UTC [Unix s]: MAVLink 2 signing timestamps count 10 us from there."""

MAV_CMD_MEDUSA_SET_FORMATION_SIDE = getattr(mavlink, "MAV_CMD_MEDUSA_SET_FORMATION_SIDE", 43100)
"""The dialect's set-d command (Contract 2: id 43100; the dialect of the h-gcs branch adds
it; the number is taken from there once it does)."""


@dataclass(frozen=True)
class Command:
    """One action of Contract 2: its MAV_CMD and fixed param1 (None: the value asked for)."""

    action: str
    label: str
    command: int
    param1: float | None
    key: str  # the monitor's key binding


COMMANDS: dict[str, Command] = {c.action: c for c in (
    Command("hold", "HOLD", mavlink.MAV_CMD_DO_PAUSE_CONTINUE, 0.0, "h"),
    Command("resume", "RESUME", mavlink.MAV_CMD_DO_PAUSE_CONTINUE, 1.0, "c"),
    Command("abort", "ABORT", mavlink.MAV_CMD_DO_FLIGHTTERMINATION, 1.0, "x"),
    Command("start", "START", mavlink.MAV_CMD_MISSION_START, 0.0, "s"),
    Command("arm", "ARM", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, "m"),
    Command("disarm", "DISARM", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, "n"),
    Command("set_d", "SET d", MAV_CMD_MEDUSA_SET_FORMATION_SIDE, None, "d"),
)}


class CommandUnavailable(Exception):
    """A command that cannot be sent (no key for that vehicle, a bad value); the message
    says why."""


class CommandSigner:
    """COMMAND_LONG frames signed with each vehicle's key from ``key_dir`` (None: none).

    A key file is read the first time its vehicle is commanded and kept; one missing or
    malformed makes that vehicle's commands unavailable (:meth:`unavailable` tells why).
    Each frame's signing timestamp is the later of ``clock`` [Unix s] and the previous one
    + 1: pymavlink only counts up from where signing was set up, so after hours of few
    commands its stamps would lag the clock, and a vehicle hearing this stream for the first
    time (restarted without its state) would refuse them as too old.
    """

    def __init__(self, key_dir: Path | None, clock: Callable[[], float] = time.time, *,
                 link_id: int | None = None, state_dir: Path | None = None) -> None:
        self.key_dir = Path(key_dir) if key_dir is not None else None
        self._clock = clock
        self.link_id = secrets.randbelow(255) + 1 if link_id is None else int(link_id)
        if not 0 <= self.link_id <= 255:
            raise ValueError(f"link id must be in 0..255, got {self.link_id}")
        self.state_dir = None if state_dir is None else Path(state_dir)
        if self.state_dir is not None:  # OSError: the caller names the flag
            self.state_dir.mkdir(mode=0o700, parents=True, exist_ok=True)
        self._mavs: dict[int, mavlink.MAVLink] = {}
        self._why: dict[int, str] = {}

    def state_file(self, sysid: int) -> Path | None:
        """Where the last timestamp of this link id to vehicle ``sysid`` is kept."""
        if self.state_dir is None:
            return None
        return self.state_dir / f"monitor-link{self.link_id}.vehicle-{sysid}.tx-signing.json"

    def unavailable(self, sysid: int) -> str | None:
        """None if vehicle ``sysid`` can be commanded, else the reason."""
        if self.key_dir is None:
            return "no --keys DIR given"
        if sysid in self._mavs:
            return None
        if sysid not in self._why:
            try:
                key = read_key_file(vehicle_key_path(self.key_dir, sysid))
            except ValueError as e:
                self._why[sysid] = str(e)
            else:
                mav = mavlink.MAVLink(None, GCS_SYSID, GCS_COMPID)
                setup_signing(mav, key, self.link_id, self.state_file(sysid),
                              clock=self._clock)
                self._mavs[sysid] = mav
                return None
        return self._why[sysid]

    def encode(self, sysid: int, action: str, value: float | None = None) -> bytes:
        """The signed COMMAND_LONG frame of ``action`` (a key of :data:`COMMANDS`) for
        vehicle ``sysid``; ``value`` is set_d's d [m]. Raises CommandUnavailable."""
        cmd = COMMANDS.get(action)
        if cmd is None:
            raise CommandUnavailable(f"unknown command {action!r}")
        p1 = cmd.param1
        if p1 is None:
            if value is None or not math.isfinite(value) or value <= 0:
                raise CommandUnavailable(f"{cmd.label} needs a value > 0, got {value!r}")
            p1 = float(value)
        why = self.unavailable(sysid)
        if why is not None:
            raise CommandUnavailable(f"vehicle {sysid}: {why}")
        mav = self._mavs[sysid]
        state = self.state_file(sysid)
        if state is not None:  # moves the stamp up to the clock and keeps it
            save_tx_timestamp(mav, state, clock=self._clock)
        else:
            now = int((self._clock() - SIGNING_EPOCH) * 100_000)
            mav.signing.timestamp = max(mav.signing.timestamp, now)
        return pack(mav, mav.command_long_encode(sysid, VEHICLE_COMPID, cmd.command, 0,
                                                 p1, 0, 0, 0, 0, 0, 0))


def gcs_heartbeat(mav: mavlink.MAVLink) -> bytes:
    """The ground station's own (unsigned) HEARTBEAT frame, packed by ``mav``."""
    return pack(mav, mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                          0, 0, mavlink.MAV_STATE_ACTIVE))
