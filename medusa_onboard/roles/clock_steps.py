"""A core's own clock made continuous: a step of the vehicle clock is found and absorbed.

A role core reads the time of every event (sensor sample, packet delivery, control tick)
from its vehicle's clock, ten times a second. Between two readings the clock advances by
one control period: a reading more than ``max_gap`` ahead of the last one, or more than
``back_tol`` behind it, is a *step* of the clock (a resync, an operator setting the time),
not time that passed. :class:`SteadyClock` absorbs such a step into ``correction`` so that
the core's time goes on from the last reading plus one period: the inner loops do not
integrate 30 s in one tick (or stop for 30 s), the path following and the pause timers
keep their pace, and the leaders' coordination stamps stay on the clock the other leader
keeps (which refuses stamps off its own time by more than 1 s ahead or 10 s behind).

Why continuity rather than the new value: a vehicle cannot tell from its own clock alone
which side of the step is right, and a formation that keeps going on the time it had is
what the other vehicles expect (their stamps and the plan's schedule go on that way); the
step is counted and reported (:attr:`SteadyClock.steps`, the leader's mode log), for the
operator to check the clock. A gap up to ``max_gap`` is taken as time (a loop that lagged).

Units: seconds. Pure: time is an argument.
"""

from __future__ import annotations

import math


class SteadyClock:
    """Readings of one clock, steps absorbed (module docstring)."""

    def __init__(self, max_gap: float = 5.0, back_tol: float = 1.0,
                 period: float = 0.1) -> None:
        self.max_gap = max_gap
        self.back_tol = back_tol
        self.period = period
        self.correction = 0.0  # raw time - core time [s]
        self.steps = 0  # steps absorbed
        self.last_step = 0.0  # the last one [s], + ahead
        self._last: float | None = None  # last core time read [s]

    def read(self, t_raw: float) -> float:
        """Core time [s] of a reading ``t_raw`` [s] of the vehicle clock; a step since the
        last reading is absorbed first."""
        if not math.isfinite(t_raw):
            raise ValueError(f"clock reading {t_raw}: not a finite time")
        t = t_raw - self.correction
        last = self._last
        if last is not None and (t - last > self.max_gap or last - t > self.back_tol):
            step = t - last - self.period
            self.correction += step
            self.steps += 1
            self.last_step = step
            t = t_raw - self.correction
        if last is None or t > last:
            self._last = t
        return t

    def core(self, t_raw: float) -> float:
        """Core time [s] of ``t_raw`` without a step check (a time from the same source
        read just before, e.g. a packet's reception start)."""
        return t_raw - self.correction

    def raw(self, t_core: float) -> float:
        """Vehicle-clock time [s] of core time ``t_core`` (a transmission's start)."""
        return t_core + self.correction
