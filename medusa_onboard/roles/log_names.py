"""The file names of a follower's tables in a log folder, one place for the daemon and the
simulator's run (which reads them back; it may not import the daemon).

The fleet's first follower writes ``estimates.csv`` and ``ranges.csv`` (the names of before
the fleet: every tool and test of one follower reads them); another follower, in the same
folder (a SITL run's ``logs/``), ``estimates_<id>.csv`` and ``ranges_<id>.csv``.
"""

from __future__ import annotations

TABLES = ("estimates", "ranges")


def follower_table(kind: str, sysid: int, followers: tuple[int, ...]) -> str:
    """The file name of follower ``sysid``'s ``kind`` table (:data:`TABLES`), ``followers``
    the fleet's ids in order (the plan's ``follower_ids``)."""
    if kind not in TABLES:
        raise ValueError(f"table must be one of {TABLES}, got {kind!r}")
    if sysid not in followers:
        raise ValueError(f"{sysid} is none of the followers {followers}")
    return f"{kind}.csv" if sysid == followers[0] else f"{kind}_{sysid}.csv"
