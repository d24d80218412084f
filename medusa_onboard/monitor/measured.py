"""A follower's measured ranges and its position covariance as the ground station keeps
them (no I/O).

The follower sends per leader the last range it measured, ``zm_<id>`` [m], and the vehicle
time of its exchange midpoint, ``zm_<id>_t`` [s]
(:mod:`medusa_onboard.links.gcs.measured_names`). :class:`MeasuredRanges` keeps the newest
of each leader and the interval between its last two distinct times (the range period as
flown: a slot cycle, longer when exchanges fail); :meth:`MeasuredRanges.ranges` gives each
with its age, the follower's vehicle time of its latest NAMED_VALUE_FLOAT minus the
range's. :func:`covariance` reads ``pos_sxx``, ``pos_sxy``, ``pos_syy`` [m^2] (formation
frame: x along psi_f_hat, y to starboard).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from medusa_onboard.links.gcs import measured_names


@dataclass(frozen=True)
class MeasuredRange:
    """The last range measured to ``leader``: ``range`` [m], ``age`` [s] (None: the
    follower's vehicle time not known yet), ``period`` [s] between its last two ranges
    (None until two were heard)."""

    leader: int
    range: float
    age: float | None
    period: float | None


@dataclass
class MeasuredRanges:
    """One follower's (see the module docstring)."""

    _range: dict[int, float] = field(default_factory=dict)
    _t: dict[int, float] = field(default_factory=dict)
    _period: dict[int, float] = field(default_factory=dict)

    def on_value(self, name: str, value: float) -> bool:
        """Take a NAMED_VALUE_FLOAT if it is a measured range's; False for other names."""
        parsed = measured_names.parse(name)
        if parsed is None or not math.isfinite(value):
            return parsed is not None
        leader, is_time = parsed
        if not is_time:
            self._range[leader] = value
            return True
        old = self._t.get(leader)
        if old is not None and value > old:
            self._period[leader] = value - old
        self._t[leader] = value
        return True

    def ranges(self, vehicle_t: float | None) -> list[MeasuredRange]:
        """Each leader's with a range and a time, by id; ``vehicle_t`` [s] the follower's
        time now (its latest message's)."""
        return [MeasuredRange(i, self._range[i],
                              None if vehicle_t is None else max(0.0, vehicle_t - self._t[i]),
                              self._period.get(i))
                for i in sorted(self._range) if i in self._t]


def covariance(values: dict[str, float]) -> tuple[float, float, float] | None:
    """(sxx, sxy, syy) [m^2] from a follower's values; None unless all three are there and
    finite."""
    cov = tuple(values.get(k) for k in ("pos_sxx", "pos_sxy", "pos_syy"))
    if any(c is None or not math.isfinite(c) for c in cov):
        return None
    return cov  # type: ignore[return-value]
