"""The ground station's view of depth (pure): a vehicle's own, and the follower's relayed.

Two ways a depth [m, positive down] reaches the shore:

- the vehicle's own telemetry, while it has a link to shore (surfaced, or the SITL's):
  SCALED_PRESSURE press_abs [hPa] -> depth (:mod:`medusa_onboard.links.gcs.sea_pressure`).
  Sent only with a valid reading, so its age tells how old the reading is;
  GLOBAL_POSITION_INT's alt, 0 without a reading, is left to the standard stations;
- relayed by a leader from the follower's range pings (0.25 m steps): the leader's
  NAMED_VALUE_FLOAT ``f_depth`` [m] and ``f_depth_t`` (the leader's vehicle time of the
  ping [s]); the age at receipt is the message's ``time_boot_ms`` minus ``f_depth_t``, so
  the reading is put at that much before its receive time.

Times are on the monitor's receive clock (the wall clock live, the log's stamps in a
replay). The newest of the readings is the follower's depth.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from medusa_onboard.links.gcs.sea_pressure import depth_of_pressure


@dataclass(frozen=True)
class DepthReading:
    """A depth [m, positive down] read at ``t`` [s, receive clock], told by ``via`` (the
    vehicle itself, or the system id of the leader that relayed it)."""

    depth: float
    t: float
    via: int

    def age(self, now: float) -> float:
        """Seconds since the reading at ``now`` [s, receive clock]."""
        return now - self.t


def from_pressure(press_abs: float, t: float, sysid: int) -> DepthReading | None:
    """The reading of a SCALED_PRESSURE press_abs [hPa] received at ``t``; None if not
    finite."""
    if not math.isfinite(press_abs):
        return None
    return DepthReading(depth_of_pressure(press_abs), t, sysid)


def relayed(f_depth: float | None, f_depth_t: float, time_boot_ms: int, t: float,
            leader: int) -> DepthReading | None:
    """The follower's depth relayed by ``leader``: ``f_depth`` [m] heard on a ping at
    ``f_depth_t`` [s, the leader's vehicle time], in a message stamped ``time_boot_ms``
    and received at ``t`` [s]; None without ``f_depth`` or with non-finite values."""
    if f_depth is None or not (math.isfinite(f_depth) and math.isfinite(f_depth_t)):
        return None
    age = max(0.0, time_boot_ms / 1000.0 - f_depth_t)
    return DepthReading(f_depth, t - age, leader)


def newest(readings: Iterable[DepthReading | None]) -> DepthReading | None:
    """The latest reading (the first of equal times), None if there is none."""
    best: DepthReading | None = None
    for r in readings:
        if r is not None and (best is None or r.t > best.t):
            best = r
    return best


def depth_cell(r: DepthReading | None, now: float, sysid: int) -> str:
    """The table's depth cell: ``12.3 4s`` (own telemetry), ``12.3 r2 4s`` (relayed by
    leader 2), ``-`` unknown."""
    if r is None:
        return "-"
    via = "" if r.via == sysid else f"r{r.via} "
    return f"{r.depth:.1f} {via}{max(0.0, r.age(now)):.0f}s"
