"""The process faults of a run (``kill``, ``stall``, ``world_freeze``) on mission time.

The world process owns simulated time, so it drives the schedule: each frame it asks
:meth:`FaultPlan.due` for the actions whose time has come and tells the orchestrator (which
acts on the processes, :mod:`sitl.multiprocess.protocol`). The plan also keeps which
vehicles are down (their daemon killed or dead: the world stops waiting for them and
zeroes their thrusters) until their restart. Semantics: :mod:`sitl.faults`. Pure: no I/O,
no clock; ``t`` is mission time [s], wall durations are seconds of wall time.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from typing import NamedTuple

from sitl.faults import Fault

_SLACK = 1e-9  # s: frame times are sums of floats


class Action(NamedTuple):
    """What the world does now: ``kind`` one of kill, restart, stall, world_freeze;
    ``sysid`` the target vehicle (None for world_freeze); ``wall`` the stall's or the
    freeze's length [s, wall] (inf: for good), nan otherwise."""

    kind: str
    sysid: int | None
    wall: float = math.nan


class FaultPlan:
    """Run-only faults in mission time, plus the vehicles that are down."""

    def __init__(self, faults: Sequence[Fault]) -> None:
        self._queue: list[tuple[float, int, Action, int]] = []  # (t, order, action, its kill)
        self._n = 0
        self._dropped: set[int] = set()  # kills not carried out: their restarts are dropped
        self.down: set[int] = set()
        for f in faults:
            if f.kind == "kill":
                kill = self._push(f.start, Action("kill", f.target))
                if f.end is not None:
                    self._push(f.end, Action("restart", f.target), kill)
            elif f.kind == "stall":
                self._push(f.start, Action("stall", f.target, f.stop - f.start))
            elif f.kind == "world_freeze":
                self._push(f.start, Action("world_freeze", None, f.stop - f.start))

    def _push(self, t: float, action: Action, kill: int = 0) -> int:
        self._n += 1  # ties: the order of the mission file (a kill before its restart)
        heapq.heappush(self._queue, (t, self._n, action, kill))
        return self._n

    def due(self, t: float) -> list[Action]:
        """The actions due at or before ``t`` [s], in time order, with :attr:`down`
        updated. A kill of a vehicle already down (and its restart), a restart of one
        that is up and a stall of one that is down are dropped (a death and a planned kill
        can overlap)."""
        out: list[Action] = []
        while self._queue and self._queue[0][0] <= t + _SLACK:
            _, n, a, kill = heapq.heappop(self._queue)
            if a.kind == "kill":
                if a.sysid in self.down:
                    self._dropped.add(n)
                    continue
                self.down.add(a.sysid)  # type: ignore[arg-type]
            elif a.kind == "restart":
                if a.sysid not in self.down or kill in self._dropped:
                    continue
                self.down.discard(a.sysid)  # type: ignore[arg-type]
            elif a.kind == "stall" and a.sysid in self.down:
                continue
            out.append(a)
        return out

    def died(self, sysid: int, t: float, restart_delay: float | None) -> None:
        """Vehicle ``sysid``'s daemon died unplanned at ``t`` [s]: it is down, and restarted
        at ``t + restart_delay`` [s] unless that is None."""
        self.down.add(sysid)
        if restart_delay is not None:
            self._push(t + restart_delay, Action("restart", sysid))

    def pending(self) -> list[tuple[float, Action]]:
        """What is still to come, (time [s], action), in time order."""
        return [(t, a) for t, _, a, _ in sorted(self._queue)]
