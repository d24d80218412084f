"""Names the ground station shows, taken from the dialect (pure): roles, modes, enums,
MAVLink text fields. A mode the dialect gains is named without changing this file."""

from __future__ import annotations

from medusa_onboard.dialect import medusa as mavlink

FOLLOWER, LEADER = "follower", "leader"


def mode_names(enum: str) -> dict[int, str]:
    """{code: short lower-case name} of a dialect enum (``MEDUSA_FOLLOWER_MODE_IN_FORMATION``
    -> ``in_formation``), without the generated ``ENUM_END``."""
    prefix = enum + "_"
    return {code: e.name.removeprefix(prefix).lower()
            for code, e in mavlink.enums[enum].items() if not e.name.endswith("_ENUM_END")}


FOLLOWER_MODES = mode_names("MEDUSA_FOLLOWER_MODE")
LEADER_MODES = mode_names("MEDUSA_LEADER_MODE")


def mode_name(role: str, code: int | None) -> str:
    """The mode's name for a vehicle of ``role`` (``mode N`` when the dialect has none)."""
    if code is None:
        return "-"
    names = FOLLOWER_MODES if role == FOLLOWER else LEADER_MODES
    return names.get(code, f"mode {code}")


def enum_name(enum: str, value: int, prefix: str = "") -> str:
    """Name of ``value`` in a dialect enum without ``prefix`` (the number if unknown)."""
    entry = mavlink.enums.get(enum, {}).get(value)
    return entry.name.removeprefix(prefix) if entry is not None else str(value)


def text_field(v: bytes | str) -> str:
    """A MAVLink char[] field as text, up to its first NUL."""
    s = v.decode("utf-8", errors="replace") if isinstance(v, bytes | bytearray) else str(v)
    return s.split("\x00", 1)[0]
