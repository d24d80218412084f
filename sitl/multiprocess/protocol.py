"""The line protocol between the world process and the orchestrator of ``medusa-sitl run``.

World -> orchestrator, one line each on the world's stdout (times: simulated ``T`` [s],
wall durations ``W`` [s]):

==========================  ==================================================================
``ready``                   the world's sockets are bound: start the daemons
``t T``                     progress, every 10 s of simulated time
``alive T``                 heartbeat: at least every :data:`ALIVE_PERIOD` of wall time,
                            also while the world waits for a vehicle (the watchdog's food)
``fault kill I T``          SIGKILL vehicle I's daemon now (answer ``ok``)
``fault stall I W T``       SIGSTOP vehicle I's daemon now, SIGCONT after W (answer ``ok``)
``fault restart I T``       start vehicle I's daemon again (answer ``ok``)
``fault world_freeze W T``  the world stops stepping and printing for W (``inf``: for good)
``up I W T``                restarted vehicle I answered, W after its restart
``stalled I W T``           no answer from vehicle I for W at T: the world stops (exit 4)
``nostart I W T``           restarted vehicle I did not answer within W: the world stops
``done T``                  the mission ended at T
==========================  ==================================================================

Orchestrator -> world, one line each on the world's stdin: ``ok`` (the last ``fault``
line was acted on) and ``died I CODE`` (vehicle I's daemon died unplanned and is to be
restarted, ``[sitl] restart_on_death``). The world waits for ``ok`` (at most
:data:`ACK_TIMEOUT`), so that a fault hits at exactly its simulated time. Pure: formatting
and parsing only.
"""

from __future__ import annotations

import math
from typing import NamedTuple

ALIVE_PERIOD = 0.25  # [s, wall] the world prints a line at least this often (<= 0.5 s)
ACK_TIMEOUT = 10.0  # [s, wall] the world waits this long for "ok" to a fault line
OK = "ok"


class Line(NamedTuple):
    """One parsed line: its first word and the numbers after it (``sysid``: the vehicle,
    ``wall`` [s], ``t`` [s, simulated]; nan where the line has none)."""

    word: str
    kind: str = ""  # fault lines: kill, stall, restart, world_freeze
    sysid: int = 0
    wall: float = math.nan
    t: float = math.nan


def progress(t: float) -> str:
    return f"t {t:.1f}"


def alive(t: float) -> str:
    return f"alive {t:.1f}"


def fault(kind: str, t: float, sysid: int | None = None, wall: float | None = None) -> str:
    """A fault line at simulated time ``t`` [s] (``wall`` [s]: a stall's or a freeze's
    length)."""
    parts = ["fault", kind]
    if sysid is not None:
        parts.append(str(sysid))
    if wall is not None:
        parts.append(f"{wall:.3f}" if math.isfinite(wall) else "inf")
    parts.append(f"{t:.3f}")
    return " ".join(parts)


def up(sysid: int, wall: float, t: float) -> str:
    return f"up {sysid} {wall:.3f} {t:.3f}"


def stalled(sysid: int, wall: float, t: float) -> str:
    return f"stalled {sysid} {wall:.3f} {t:.3f}"


def nostart(sysid: int, wall: float, t: float) -> str:
    return f"nostart {sysid} {wall:.3f} {t:.3f}"


def done(t: float) -> str:
    return f"done {t:.1f}"


def died(sysid: int, code: int | None) -> str:
    return f"died {sysid} {code if code is not None else 'none'}"


def parse(text: str) -> Line | None:
    """The line ``text`` (either direction), or None when it is not one of the protocol's."""
    p = text.split()
    if not p:
        return None
    try:
        w = p[0]
        if w in ("t", "alive", "done") and len(p) == 2:
            return Line(w, t=float(p[1]))
        if w in ("ready", OK) and len(p) == 1:
            return Line(w)
        if w == "fault" and len(p) >= 2:
            kind = p[1]
            if kind == "world_freeze" and len(p) == 4:
                return Line(w, kind, wall=float(p[2]), t=float(p[3]))
            if kind in ("kill", "restart") and len(p) == 4:
                return Line(w, kind, int(p[2]), t=float(p[3]))
            if kind == "stall" and len(p) == 5:
                return Line(w, kind, int(p[2]), float(p[3]), float(p[4]))
            return None
        if w in ("up", "stalled", "nostart") and len(p) == 4:
            return Line(w, sysid=int(p[1]), wall=float(p[2]), t=float(p[3]))
        if w == "died" and len(p) == 3:
            return Line(w, sysid=int(p[1]), wall=math.nan if p[2] == "none" else float(p[2]))
    except ValueError:
        return None
    return None
