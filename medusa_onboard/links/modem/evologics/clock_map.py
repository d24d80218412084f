"""The map between the host's clock and an EvoLogics modem's clock (pure, no I/O).

A sample is one clock read (``AT?CLOCK``): the host wrote the command at ``t_sent`` and
had the answer at ``t_recv`` (host clock [s]); the modem read its clock, ``modem`` [s],
somewhere in between. Host latency is positive both ways, so the true offset
``modem - host`` lies in ``[modem - t_recv, modem - t_sent]``: the sample with the shortest
round trip bounds it best (NTP's rule, the lower envelope of the round trips). The map is

    modem(t) = t + offset + drift * (t - t_ref)

with ``t_ref``, ``offset`` the midpoint of the best recent sample, and ``drift`` [s/s]
the slope between the best sample of the older half of the window and that of the newer
half, once they are :attr:`ClockMap.min_span` seconds apart (0 before: a quartz drifts by
tens of ppm, 1 ms in a minute at worst, well below the IMS lead).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass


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

    def __init__(self, window: int = 32, min_span: float = 30.0) -> None:
        self.samples: deque[ClockSample] = deque(maxlen=window)
        self.min_span = min_span
        self.offset = 0.0
        self.drift = 0.0
        self.t_ref = 0.0
        self.rejected = 0
        """Reads refused (answer before the command, or a clock that went backwards)."""

    @property
    def known(self) -> bool:
        return bool(self.samples)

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
        self._fit()
        return True

    def reset(self) -> None:
        """Forget every sample (a new connection: the modem may have rebooted)."""
        self.samples.clear()
        self.offset = self.drift = self.t_ref = 0.0

    def _fit(self) -> None:
        s = list(self.samples)
        best = min(s[len(s) // 2 :], key=lambda c: c.rtt)
        old = min(s[: len(s) // 2], key=lambda c: c.rtt) if len(s) > 1 else best
        if best.mid - old.mid >= self.min_span:
            self.drift = (best.modem - old.modem) / (best.mid - old.mid) - 1.0
        self.t_ref = best.mid
        self.offset = best.modem - best.mid

    @property
    def uncertainty(self) -> float:
        """Half the best recent round trip: how far the offset may be off [s]."""
        s = list(self.samples)
        return 0.5 * min(c.rtt for c in s[len(s) // 2 :]) if s else float("inf")

    def to_modem(self, t_host: float) -> float:
        """Modem time [s] at host time ``t_host`` [s]."""
        return t_host + self.offset + self.drift * (t_host - self.t_ref)

    def to_host(self, t_modem: float) -> float:
        """Host time [s] at modem time ``t_modem`` [s] (the inverse of :meth:`to_modem`)."""
        return (t_modem - self.offset + self.drift * self.t_ref) / (1.0 + self.drift)
