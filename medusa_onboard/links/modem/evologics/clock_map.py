"""The map between the host's clock and an EvoLogics modem's clock (pure, no I/O).

A sample is one clock read (``AT?CLOCK``): the host wrote the command at ``t_sent`` and
had the answer at ``t_recv`` (host clock [s]); the modem read its clock, ``modem`` [s],
at some instant in between. Host latency is positive both ways, so that instant is in
``[t_sent, t_recv]`` for certain: every read is a hard constraint on the line

    modem(t) = offset + rate * t

At a given rate each read bounds the offset to ``[modem - rate t_recv, modem - rate
t_sent]``; the offset is the middle of the intersection over the window and
:attr:`ClockMap.uncertainty` half its width. So one read with a short round trip pins the
offset (NTP's rule), and many reads with long ones still narrow it. The rate is the one
that leaves the widest intersection (see :meth:`ClockMap._fit`): as the window spans more
time, fewer rates keep every read's bounds overlapping. Reads whose bounds cannot all meet
at any rate within :data:`MAX_DRIFT` of 1 (a clock step) restart the window.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

SLACK = 2e-6
"""Each read's bounds are widened by this [s]: the modem's microsecond rounding."""
MAX_DRIFT = 1e-3
"""The largest rate error a modem clock is taken to have [s/s] (a quartz: tens of ppm)."""


@dataclass(frozen=True, slots=True)
class ClockSample:
    t_sent: float
    t_recv: float
    modem: float

    @property
    def rtt(self) -> float:
        """Host round trip of the read [s]."""
        return self.t_recv - self.t_sent

    @property
    def mid(self) -> float:
        """Host time of the read's midpoint [s]."""
        return 0.5 * (self.t_sent + self.t_recv)


class ClockMap:
    """Host <-> modem clock map from clock reads (see the module docstring)."""

    def __init__(self, window: int = 32) -> None:
        self.samples: deque[ClockSample] = deque(maxlen=window)
        self.rate = 1.0
        self._offset = 0.0  # modem time at host time 0 [s]
        self.uncertainty = math.inf
        """How far :meth:`to_modem` may be off at the reads [s] (half the offset's
        feasible interval)."""
        self.rejected = 0
        """Reads refused (answer before the command, or a clock that went backwards)."""
        self.restarts = 0
        """Windows restarted because their reads could not all be right (a clock step)."""

    @property
    def known(self) -> bool:
        return bool(self.samples)

    @property
    def drift(self) -> float:
        """The modem clock's rate error [s/s] (+: fast)."""
        return self.rate - 1.0

    @property
    def offset(self) -> float:
        """modem - host at the newest read [s]."""
        if not self.samples:
            return 0.0
        t = self.samples[-1].mid
        return self.to_modem(t) - t

    def add(self, t_sent: float, t_recv: float, modem: float) -> bool:
        """Add a clock read; False (and counted) when it cannot be right."""
        if t_recv < t_sent:
            self.rejected += 1
            return False
        if self.samples and modem < self.samples[-1].modem:
            if modem > self.samples[-1].modem - 1.0:
                self.rejected += 1
                return False
            self.samples.clear()  # more than 1 s back: the modem restarted its clock
        self.samples.append(ClockSample(t_sent, t_recv, modem))
        if not self._fit():
            self.restarts += 1
            newest = self.samples[-1]
            self.samples.clear()
            self.samples.append(newest)
            self._fit()
        return True

    def reset(self) -> None:
        """Forget every sample (a new connection: the modem may have rebooted)."""
        self.samples.clear()
        self.rate, self._offset, self.uncertainty = 1.0, 0.0, math.inf

    def _bounds(self, rate: float) -> tuple[float, float]:
        """The offsets every read allows at ``rate``: (lowest, highest) [s]."""
        s = self.samples
        return (max(c.modem - rate * c.t_recv for c in s) - SLACK,
                min(c.modem - rate * c.t_sent for c in s) + SLACK)

    def _width(self, rate: float) -> float:
        lo, hi = self._bounds(rate)
        return hi - lo

    def _fit(self) -> bool:
        """Rate and offset from the window; False when its reads contradict each other.

        The width of the feasible offsets is a concave function of the rate (the upper
        bound is a minimum of lines, the lower a maximum): its largest value is found by
        ternary search within :data:`MAX_DRIFT` of 1, and the rate is the middle of the
        rates that keep at least half that width (1 itself while the reads are too close
        in time to tell one rate from another)."""
        lo, hi = 1.0 - MAX_DRIFT, 1.0 + MAX_DRIFT
        a, b = lo, hi
        for _ in range(80):
            m1, m2 = a + (b - a) / 3, b - (b - a) / 3
            if self._width(m1) < self._width(m2):
                a = m1
            else:
                b = m2
        best = 0.5 * (a + b)
        w_best = self._width(best)
        if w_best < 0.0:
            return False
        ends = []
        for far in (lo, hi):
            near = best
            if self._width(far) >= 0.5 * w_best:
                ends.append(far)
                continue
            for _ in range(60):
                mid = 0.5 * (near + far)
                near, far = (mid, far) if self._width(mid) >= 0.5 * w_best else (near, mid)
            ends.append(near)
        rate = 0.5 * (ends[0] + ends[1])
        o_lo, o_hi = self._bounds(rate)
        if o_lo > o_hi:
            rate = best
            o_lo, o_hi = self._bounds(rate)
        self.rate = rate
        self._offset = 0.5 * (o_lo + o_hi)
        self.uncertainty = 0.5 * (o_hi - o_lo)
        return True

    def to_modem(self, t_host: float) -> float:
        """Modem time [s] at host time ``t_host`` [s]."""
        return self._offset + self.rate * t_host

    def to_host(self, t_modem: float) -> float:
        """Host time [s] at modem time ``t_modem`` [s] (the inverse of :meth:`to_modem`)."""
        return (t_modem - self._offset) / self.rate
