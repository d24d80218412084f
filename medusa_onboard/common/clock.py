"""The vehicle's clock, as the daemon's asyncio tasks see it.

- :class:`MonotonicClock`: hardware; seconds of ``time.monotonic()`` since start.
- :class:`LockstepClock`: SITL; time only moves when the vehicle interface receives a
  sensor frame stamped with simulated time (PX4/ArduPilot lockstep), so the autopilot cannot
  tell simulated from real time and a run gives the same result at any speed. It moves
  forward (:meth:`LockstepClock.advance`) except when the vehicle's clock is stepped back
  (a resync, SITL's ``clock_jump``): :meth:`LockstepClock.step_back`.

Both give ``now()`` [s] and ``await sleep_until(t)``.
"""

from __future__ import annotations

import asyncio
import time
from abc import ABC, abstractmethod


class Clock(ABC):
    @abstractmethod
    def now(self) -> float:
        """Current vehicle time [s]."""

    @abstractmethod
    async def sleep_until(self, t: float) -> None:
        """Return once ``now() >= t``."""


class MonotonicClock(Clock):
    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0

    async def sleep_until(self, t: float) -> None:
        delay = t - self.now()
        if delay > 0:
            await asyncio.sleep(delay)


class LockstepClock(Clock):
    """Simulated time, advanced by :meth:`advance`; backwards only by :meth:`step_back`."""

    def __init__(self, t0: float = 0.0) -> None:
        self._t = t0
        self._waiters: list[tuple[float, asyncio.Future[None]]] = []

    def now(self) -> float:
        return self._t

    def advance(self, t: float) -> None:
        """Move time to ``t`` [s] and wake every sleeper whose deadline has come."""
        if t < self._t:
            raise ValueError(f"lockstep time cannot go backwards ({t} < {self._t})")
        self._t = t
        keep = []
        for deadline, fut in self._waiters:
            if deadline <= t:
                if not fut.done():
                    fut.set_result(None)
            else:
                keep.append((deadline, fut))
        self._waiters = keep

    def step_back(self, t: float) -> None:
        """The vehicle clock stepped back to ``t`` [s] (< now): ``now()`` reads ``t`` from
        here on. A sleeper keeps its deadline, a time on this clock: it wakes when the clock
        reaches it again (what an absolute timer does when the clock is set back)."""
        if not t < self._t:
            raise ValueError(f"a step back must go back ({t} >= {self._t}): use advance()")
        self._t = t

    async def sleep_until(self, t: float) -> None:
        if t <= self._t:
            return
        fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self._waiters.append((t, fut))
        await fut
