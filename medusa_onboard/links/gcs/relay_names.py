"""The NAMED_VALUE_FLOAT names under which a leader relays what it hears of each follower.

A submerged follower reaches the shore through the leaders: each leader sends, for a
follower, its mode as its pings report it (``mode``, MEDUSA_FOLLOWER_MODE, 0 = not heard),
the leader's vehicle time of its last ping heard (``heard`` [s]) and, once a ping carried
it, its depth (``depth`` [m, positive down, 0.25 m steps]) with the leader's vehicle time
of that ping (``depth_t`` [s]; sent after ``depth`` in each burst).

Names (at most 10 characters, MAVLink's limit):

- the fleet's first follower: ``f_mode``, ``f_heard``, ``f_depth``, ``f_depth_t``, the names
  of before the fleet, so QGroundControl / MAVProxy views and logs of one follower hold;
- with more than one follower, every follower ``i`` (the first too) also as
  ``f<i>_mode``, ``f<i>_heard``, ``f<i>_depth``, ``f<i>_dep_t`` (``f255_dep_t``: 10
  characters), so the ground station knows whose they are.

A ground station takes the keyed names when a leader sends them and the unkeyed ones as the
only follower's otherwise (:func:`parse`). Pure: no I/O.
"""

from __future__ import annotations

FIELDS = ("mode", "heard", "depth", "depth_t")
"""What is relayed of a follower (see the module docstring)."""

_FIRST = {"mode": "f_mode", "heard": "f_heard", "depth": "f_depth", "depth_t": "f_depth_t"}
_KEYED = {"mode": "mode", "heard": "heard", "depth": "depth", "depth_t": "dep_t"}
_FIELD_OF_FIRST = {v: k for k, v in _FIRST.items()}
_FIELD_OF_KEYED = {v: k for k, v in _KEYED.items()}


def name(field: str, follower: int | None = None) -> str:
    """The NAMED_VALUE_FLOAT name of ``field`` (:data:`FIELDS`) for ``follower`` (a system
    id, 1..255), or the first follower's unkeyed name when ``follower`` is None."""
    if follower is None:
        return _FIRST[field]
    if not 1 <= follower <= 255:
        raise ValueError(f"follower id must be in 1..255, got {follower}")
    return f"f{follower}_{_KEYED[field]}"


def parse(value_name: str) -> tuple[int | None, str] | None:
    """``(follower id or None for the unkeyed first follower's, field)`` of a relay name,
    None for any other name (``"f4_dep_t"`` -> ``(4, "depth_t")``)."""
    if value_name in _FIELD_OF_FIRST:
        return None, _FIELD_OF_FIRST[value_name]
    head, sep, tail = value_name.partition("_")
    if not sep or len(head) < 2 or head[0] != "f" or not head[1:].isdigit():
        return None
    field = _FIELD_OF_KEYED.get(tail)
    follower = int(head[1:])
    if field is None or not 1 <= follower <= 255 or head[1] == "0":
        return None
    return follower, field
