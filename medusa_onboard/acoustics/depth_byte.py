"""The follower's depth in one byte: the ``depth`` field of MEDUSA_RANGE_PING.

Encoding (``dialect/medusa.xml``): 0 = no depth sent (a surface vehicle, or no valid
reading; MAVLink 2 truncates the trailing zero byte, so such a ping is byte for byte the
ping without the field), else ``1 + round(depth / DEPTH_STEP)`` saturated at 255: depths 0
.. 63.5 m [m, positive down] in 0.25 m steps, within 0.125 m. A reading above the surface
(negative, a pressure sensor's offset) is sent as 0 m; one deeper than 63.5 m as 63.5 m.
"""

from __future__ import annotations

import math

DEPTH_STEP = 0.25
"""Resolution of the ping's depth byte [m]."""

DEPTH_MAX = 254 * DEPTH_STEP
"""Deepest depth the byte tells [m] (63.5 m); deeper readings saturate there."""


def depth_to_byte(depth: float | None) -> int:
    """Depth [m, positive down] or None -> the ping's byte (0 = not sent; see the module
    docstring). A non-finite reading is not a reading: 0."""
    if depth is None or not math.isfinite(depth):
        return 0
    return 1 + max(0, min(254, math.floor(depth / DEPTH_STEP + 0.5)))


def byte_to_depth(b: int) -> float | None:
    """The ping's byte 0..255 -> depth [m, positive down], None for 0 (not sent)."""
    if not 0 <= b <= 255:
        raise ValueError(f"depth byte must be in 0..255, got {b!r}")
    return None if b == 0 else (b - 1) * DEPTH_STEP
