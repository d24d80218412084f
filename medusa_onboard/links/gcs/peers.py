"""Where the telemetry goes: the configured ground stations, and learnt ones when allowed.

The configured addresses (the vehicle config's ``[profile.*] gcs`` host/port) always get
the telemetry. Another address that sends a valid frame is *learnt* only when the config
allows it (``allow_others``, off by default: telemetry tells where the vehicles are), at
most ``max_peers`` of them, and dropped after ``peer_timeout`` s of wall time without a
frame from it. A datagram from any other address is not answered at all (not even read
further: :meth:`Peers.admits`): a parameter list or a mission asked for in 13 bytes is a
kilobyte or two back, so answering strangers would make every vehicle a traffic amplifier
and tell anyone its tuning. Answers to requests (a parameter, a command) go back to the
admitted address that asked.

The configured addresses are resolved (:meth:`Peers.resolve`, at the link's open) to the
(IP, port) pairs ``recvfrom`` reports, so ``localhost:14550`` admits ``127.0.0.1:14550``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from medusa_onboard.links.datagram import resolve

Address = tuple[str, int]


class Throttle:
    """At most one report per ``period`` (wall seconds): :meth:`due` says whether to report
    now and how many were held back since the last report."""

    def __init__(self, period: float) -> None:
        self.period = period
        self._last = -math.inf
        self._held = 0

    def due(self, now: float) -> int | None:
        """None: hold this one back (counted); else report it, with the number held."""
        if now - self._last < self.period:
            self._held += 1
            return None
        held, self._last, self._held = self._held, now, 0
        return held


class Peers:
    """The destination policy of the module docstring; times are wall seconds."""

    def __init__(self, configured: Sequence[Address], *, allow_others: bool = False,
                 max_peers: int = 4, peer_timeout: float = 10.0) -> None:
        if peer_timeout <= 0:
            raise ValueError("peer_timeout must be > 0")
        self.configured: tuple[Address, ...] = tuple((h, int(p)) for h, p in configured)
        self.allow_others = allow_others
        self.max_peers = max_peers
        self.peer_timeout = peer_timeout
        self.learnt: dict[Address, float] = {}  # address -> wall time of its last frame
        self.learnt_total = 0
        self.dropped_total = 0
        self.refused_total = 0  # frames from addresses not learnt (not allowed, or full)
        self._admitted: set[Address] = set(self.configured)

    def resolve(self) -> None:
        """Admit the addresses the configured hosts resolve to (ValueError: one cannot be
        resolved)."""
        for h, p in self.configured:
            self._admitted |= resolve(h, p, "ground station")

    def admits(self, addr: Address) -> bool:
        """A datagram from ``addr`` may be read: a configured ground station, a learnt one,
        or (``allow_others``) one that may still be learnt."""
        addr = (addr[0], int(addr[1]))
        return (addr in self._admitted or addr in self.learnt
                or (self.allow_others and len(self.learnt) < self.max_peers))

    def heard(self, addr: Address, now: float) -> str | None:
        """A valid frame from ``addr`` at ``now``; returns "learnt" when it became a
        destination by it, None otherwise."""
        addr = (addr[0], int(addr[1]))
        if addr in self._admitted:
            return None
        if addr in self.learnt:
            self.learnt[addr] = now
            return None
        if not self.allow_others or len(self.learnt) >= self.max_peers:
            self.refused_total += 1
            return None
        self.learnt[addr] = now
        self.learnt_total += 1
        return "learnt"

    def expire(self, now: float) -> list[Address]:
        """Drop the learnt addresses silent for more than ``peer_timeout``; returns them."""
        gone = [a for a, t in self.learnt.items() if now - t > self.peer_timeout]
        for a in gone:
            del self.learnt[a]
        self.dropped_total += len(gone)
        return gone

    def destinations(self) -> list[Address]:
        """Every address the telemetry goes to now."""
        return [*self.configured, *self.learnt]
