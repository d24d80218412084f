"""The follower's proximity guard: a check on the *measured* ranges, not on the estimate.

A two-way acoustic range can only be too long (multipath adds path length; the noise is
a few decimetres), so a short measured range is real even when the estimator is wrong,
as it is after one leader went silent and the position along the unheard direction
drifts. The guard looks at the last measured range of each leader (accepted by the
estimator or not) while it is at most ``max_age`` old: below ``trigger`` it *trips* and
the follower stops (thrusters off; the leaders go on along the path, away from it, or are
paused and still) until every fresh range is above ``trigger + release``.

``trigger = max(min_fraction d, min_distance) + margin`` [m]: the bound the follower must
keep to any vehicle (0.4 d, at least 4 m: the issue's bound) plus what it can close in
before the guard sees it and glides afterwards: one ranging cycle (4 s) at a closing speed
of up to 0.25 m/s, plus 2 m of glide from 0.5 m/s with the thrusters off. With d = 13 m it
trips under 8.2 m, which none of the missions' healthy runs reach (their closest approach
is 9-12 m, benchmarks/README.md "Fault scenarios"), so it changes nothing there.

Pure: time is an argument, units metres and seconds.
"""

from __future__ import annotations

import math

from pydantic import Field

from medusa_onboard.common.config import Model


class GuardConfig(Model):
    """``[follower.core.guard]``: when the measured ranges stop the follower."""

    enabled: bool = Field(True, description="stop the follower when a measured range is short")
    min_fraction: float = Field(
        0.4, ge=0, le=1, description="the distance to keep to any vehicle, as a share of d [-]")
    min_distance: float = Field(
        4.0, ge=0, description="the distance to keep, at least [m]")
    margin: float = Field(
        3.0, ge=0, description="the guard trips this much before the distance to keep [m]: "
        "one ranging cycle of closing in, and the glide to rest")
    release: float = Field(
        1.0, ge=0, description="hysteresis: released when every fresh range is this much "
        "above the trigger [m]")
    max_age: float = Field(
        10.0, gt=0, description="a measured range counts this long after its exchange [s]")


class RangeGuard:
    """The guard of the module docstring for a formation of side ``d`` [m]."""

    def __init__(self, cfg: GuardConfig, d: float) -> None:
        self.cfg = cfg
        self.d = d
        self._last: dict[int, tuple[float, float]] = {}  # leader -> (t_mid [s], range [m])
        self.tripped = False
        self.trips = 0  # how many times it tripped

    @property
    def trigger(self) -> float:
        """The range [m] under which the guard trips."""
        cfg = self.cfg
        return max(cfg.min_fraction * self.d, cfg.min_distance) + cfg.margin

    def on_range(self, leader: int, t_mid: float, r: float) -> None:
        """A measured range ``r`` [m] of ``leader``, exchange midpoint ``t_mid`` [s]."""
        held = self._last.get(leader)
        if held is None or t_mid >= held[0]:
            self._last[leader] = (t_mid, r)

    def closest(self, t: float) -> tuple[int, float] | None:
        """(leader, range [m]) of the shortest range at most ``max_age`` old at ``t``."""
        fresh = [(r, i) for i, (tm, r) in self._last.items() if t - tm <= self.cfg.max_age]
        if not fresh:
            return None
        r, i = min(fresh)
        return i, r

    def update(self, t: float) -> str | None:
        """Trip or release at ``t`` [s]; the reason when the state changed, else None."""
        if not self.cfg.enabled:
            self.tripped = False
            return None
        near = self.closest(t)
        trigger = self.trigger
        if not self.tripped and near is not None and near[1] < trigger:
            self.tripped = True
            self.trips += 1
            return (f"guard: range to leader {near[0]} {near[1]:.1f} m under "
                    f"{trigger:.1f} m, stop")
        if self.tripped and (near is None or near[1] > trigger + self.cfg.release):
            self.tripped = False
            what = "no fresh range" if near is None else f"closest range {near[1]:.1f} m"
            return f"guard released: {what}"
        return None

    def set_side(self, d: float) -> None:
        """A new formation side [m] (the operator's set d)."""
        if not (d > 0 and math.isfinite(d)):
            raise ValueError(f"d = {d}: must be a finite number > 0")
        self.d = d
