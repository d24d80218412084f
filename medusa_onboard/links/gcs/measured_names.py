"""The NAMED_VALUE_FLOAT names under which a follower sends the last range it measured to
each leader.

Per leader ``<id>`` (its system id, 0..255): ``zm_<id>`` [m], the last range measured to it
(slant, as received; ``owtt``: the pseudo-range minus the estimated clock offset), and
``zm_<id>_t`` [s], the follower's vehicle time of that range's exchange midpoint (its age
is the message's time_boot_ms minus it). At most 8 characters (MAVLink's limit: 10).
Pure: no I/O.
"""

from __future__ import annotations


def names(leader: int) -> tuple[str, str]:
    """``(zm_<id>, zm_<id>_t)`` for ``leader`` (a system id, 0..255)."""
    if not 0 <= leader <= 255:
        raise ValueError(f"leader id must be in 0..255, got {leader}")
    return f"zm_{leader}", f"zm_{leader}_t"


def parse(value_name: str) -> tuple[int, bool] | None:
    """``(leader id, is the time)`` of a measured-range name, None for any other name
    (``"zm_3_t"`` -> ``(3, True)``)."""
    parts = value_name.split("_")
    if len(parts) not in (2, 3) or parts[0] != "zm" or not parts[1].isdigit():
        return None
    if len(parts) == 3 and parts[2] != "t":
        return None
    leader = int(parts[1])
    return (leader, len(parts) == 3) if leader <= 255 else None
