"""Thinned, bounded tracks of the vehicles for the browser ground station (no I/O).

A vehicle's position [m, local NED: x north, y east of the mission origin] is kept only
when it is at least :attr:`Thinning.min_distance` m from the last point kept AND at least
:attr:`Thinning.min_interval` s after it (receive clock), in a ring of at most
:attr:`Thinning.max_points` points per vehicle: a one-hour run holds at most that many
points per vehicle in the server and in the page, whatever the telemetry rate.

Every point kept gets a sequence number per vehicle, so a page that has points up to
``seq`` is sent only the newer ones (:meth:`Tracks.since`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Thinning:
    """How tracks are thinned and bounded."""

    min_distance: float = 1.0  # m between two points kept
    min_interval: float = 1.0  # s between two points kept
    max_points: int = 3600  # per vehicle (one hour at one point a second)


@dataclass
class Track:
    """One vehicle's kept points ``(seq, t [s], x [m], y [m])``, oldest first."""

    points: deque[tuple[int, float, float, float]]
    next_seq: int = 0


@dataclass
class Tracks:
    """The kept tracks of every vehicle, by system id (see the module docstring)."""

    thinning: Thinning = field(default_factory=Thinning)
    by_id: dict[int, Track] = field(default_factory=dict)

    def add(self, sysid: int, t: float, x: float | None, y: float | None) -> bool:
        """Offer a position at ``t``; True when it was kept."""
        if x is None or y is None or not (math.isfinite(x) and math.isfinite(y)):
            return False
        tr = self.by_id.get(sysid)
        if tr is None:
            tr = self.by_id[sysid] = Track(deque(maxlen=self.thinning.max_points))
        if tr.points:
            _, t0, x0, y0 = tr.points[-1]
            th = self.thinning
            if t - t0 < th.min_interval or math.hypot(x - x0, y - y0) < th.min_distance:
                return False
        tr.points.append((tr.next_seq, t, x, y))
        tr.next_seq += 1
        return True

    def since(self, cursors: dict[int, int]) -> dict[int, list[list[float]]]:
        """Per vehicle the points ``[x, y]`` with a sequence number >= its cursor (absent:
        all), and moves the cursors past them (the page's copy is then up to date)."""
        out: dict[int, list[list[float]]] = {}
        for sysid, tr in self.by_id.items():
            start = cursors.get(sysid, 0)
            new = []
            for seq, _, x, y in reversed(tr.points):  # the newest first: stop at the cursor
                if seq < start:
                    break
                new.append([round(x, 2), round(y, 2)])
            new.reverse()
            if new:
                out[sysid] = new
            cursors[sysid] = tr.next_seq
        return out

    def size(self) -> int:
        """Points held, every vehicle together."""
        return sum(len(tr.points) for tr in self.by_id.values())
