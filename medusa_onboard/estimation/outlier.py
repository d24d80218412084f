"""Sliding-window outlier filter for acoustic ranges (paper III-B).

Multipath makes a reply travel a longer path than the direct one, so outliers are ranges
that are too *long*. The filter keeps the last ``window`` measurements of one leader
(accepted or not), fits a robust line through them (Theil-Sen: the median of pairwise
slopes, which tolerates up to ~29 % bad points) and predicts the range now. A new range is
rejected when it exceeds the prediction by more than the gate

    max_excess + spread_gain * MAD(window residuals about the line)
               + gap_growth * max(0, time since the last accepted range - gap_free)

or falls short of it by more than ``max_deficit`` plus the same spread term. The spread
term widens the gate when the range bends (the vehicles turn) and a line no longer fits,
so true ranges are not thrown away exactly when the controller needs them; the gap term
does the same after a run of losses, when a line extrapolated over a long gap is no longer
to be trusted. Rejected ranges
stay in the window, so a true jump is accepted once it repeats.
"""

from __future__ import annotations

from collections import deque
from statistics import median

from pydantic import Field

from medusa_onboard.common.config import Model


class OutlierConfig(Model):
    window: int = Field(6, ge=3, le=50, description="measurements kept per leader")
    min_samples: int = Field(3, ge=2, description="accept everything until this many are held")
    max_excess: float = Field(1.5, gt=0, description="gate for too-long ranges [m]")
    max_deficit: float = Field(3.0, gt=0, description="gate for too-short ranges [m]")
    spread_gain: float = Field(4.0, ge=0, description="gate widening per m of residual MAD")
    gap_growth: float = Field(0.5, ge=0, description="gate widening per s of data gap [m/s]")
    gap_free: float = Field(8.0, ge=0, description="gaps up to this need no widening [s]")
    max_age: float = Field(40.0, gt=0, description="forget measurements older than this [s]")



class SlidingWindowOutlierFilter:
    """One per leader. :meth:`check` returns True when the range is accepted."""

    def __init__(self, cfg: OutlierConfig) -> None:
        self.cfg = cfg
        self._window: deque[tuple[float, float]] = deque(maxlen=cfg.window)
        self.accepted = 0
        self.rejected = 0
        self._t_accepted: float | None = None

    def expected(self, t: float) -> tuple[float, float] | None:
        """Robust line prediction of the range at ``t`` and the residual MAD [m], or None."""
        pts = [p for p in self._window if t - p[0] <= self.cfg.max_age]
        if len(pts) < self.cfg.min_samples:
            return None
        slopes = [
            (z2 - z1) / (t2 - t1)
            for i, (t1, z1) in enumerate(pts)
            for (t2, z2) in pts[i + 1 :]
            if t2 > t1
        ]
        slope = median(slopes) if slopes else 0.0
        intercept = median(z - slope * (ti - t) for ti, z in pts)
        mad = median(abs(z - slope * (ti - t) - intercept) for ti, z in pts)
        return intercept, mad

    def check(self, t: float, z: float) -> bool:
        """Classify the range ``z`` [m] measured at ``t`` [s] and add it to the window."""
        ref = self.expected(t)
        self._window.append((t, z))
        ok = True
        if ref is not None:
            pred, mad = ref
            gap = t - (self._t_accepted if self._t_accepted is not None else t)
            widen = self.cfg.spread_gain * mad
            widen += self.cfg.gap_growth * max(0.0, gap - self.cfg.gap_free)
            ok = -(self.cfg.max_deficit + widen) <= z - pred <= self.cfg.max_excess + widen
        if ok:
            self.accepted += 1
            self._t_accepted = t
        else:
            self.rejected += 1
        return ok
