"""What each leader relays of each follower, as the ground station reads it (pure).

A leader sends, per follower, its mode, when it last heard it and its depth
(:mod:`medusa_onboard.links.gcs.relay_names`): the fleet's first follower under the names
of before the fleet (``f_mode`` ...), and with more than one follower every one under
names keyed by its id (``f4_mode`` ...). :class:`LeaderRelay` keeps one leader's, by key
(a follower id, or None for the unkeyed names); :meth:`LeaderRelay.of` says whose the
unkeyed ones are: the only follower's, when the leader sends no keyed name (a mission of
one follower, every log of before the fleet).

Times: ``heard`` on the leader's vehicle clock [s] (as sent: comparable between the
leaders of a SITL run or on GNSS time); a relayed depth on the monitor's receive clock
(:func:`medusa_onboard.monitor.depth.relayed`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from medusa_onboard.links.gcs import relay_names
from medusa_onboard.monitor.depth import DepthReading, relayed


@dataclass
class Relayed:
    """One follower as one leader relays it."""

    mode: int = 0  # MEDUSA_FOLLOWER_MODE as its pings report it, 0 = not heard
    heard: float | None = None  # the leader's vehicle time of its last ping [s]
    depth: DepthReading | None = None  # its depth as the leader's pings carried it
    _depth_value: float | None = field(default=None, repr=False)  # f_depth, until f_depth_t


@dataclass
class LeaderRelay:
    """One leader's relayed followers, by key (follower id; None: the unkeyed names)."""

    by_key: dict[int | None, Relayed] = field(default_factory=dict)

    def on_value(self, name: str, value: float, time_boot_ms: int, t: float,
                 leader: int) -> bool:
        """Take one NAMED_VALUE_FLOAT of leader ``leader`` received at ``t`` [s]; False
        when ``name`` is not a relay name."""
        parsed = relay_names.parse(name)
        if parsed is None:
            return False
        key, what = parsed
        r = self.by_key.setdefault(key, Relayed())
        if what == "mode":
            r.mode = int(value)
        elif what == "heard":
            r.heard = value
        elif what == "depth":
            r._depth_value = value
        else:  # depth_t: after depth in each burst
            r.depth = relayed(r._depth_value, value, time_boot_ms, t, leader) or r.depth
        return True

    @property
    def keyed(self) -> tuple[int, ...]:
        """The follower ids this leader relays under their own names."""
        return tuple(sorted(k for k in self.by_key if k is not None))

    def of(self, follower: int | None, only: int | None) -> Relayed | None:
        """What this leader relays of ``follower``: its keyed entry; the unkeyed one when
        the leader sends no keyed name and ``follower`` is ``only``, the follower the
        unkeyed names are taken for (the ground station's lowest id)."""
        if follower is not None and follower in self.by_key:
            return self.by_key[follower]
        if self.keyed or follower != only:
            return None
        return self.by_key.get(None)
