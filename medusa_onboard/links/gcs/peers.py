"""Where the telemetry goes: the configured ground stations, and learnt ones when allowed.

The configured addresses (the vehicle config's ``[profile.*] gcs`` host/port) always get
the telemetry. Another address that sends a valid frame is *learnt* only when the config
allows it (``allow_others``, off by default: telemetry tells where the vehicles are), at
most ``max_peers`` of them, and dropped after ``peer_timeout`` s of wall time without a
frame from it. Answers to requests (a parameter, a command) always go back to the address
that asked, learnt or not.
"""

from __future__ import annotations

from collections.abc import Sequence

Address = tuple[str, int]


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

    def heard(self, addr: Address, now: float) -> str | None:
        """A valid frame from ``addr`` at ``now``; returns "learnt" when it became a
        destination by it, None otherwise."""
        addr = (addr[0], int(addr[1]))
        if addr in self.configured:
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
