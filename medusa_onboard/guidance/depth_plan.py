"""The follower's depth plan: segments on a plan clock (pure, no I/O, no clock).

Depth z [m] positive down, the surface is z = 0. The *plan clock* t_plan [s] starts at 0
when the dive starts and runs only while the follower follows: the caller freezes it during
a hold or a pause (``control.depth_supervisor`` keeps it). A mission gives the plan as::

    [[follower.core.depth.plan]]
    at = 0            # s of plan clock at which this segment begins
    depth = 5         # its depth [m]; "surface" = 0
    [[follower.core.depth.plan]]
    at = 120
    depth = 15
    rate = 0.1        # ramp there at 0.1 m/s; left out = a step

Segment i holds from ``at_i`` to ``at_{i+1}`` (the last one for good). At ``at_i`` the
reference leaves the depth it has (the previous segment's, reached or not; the surface
before the first segment) for ``depth_i``: at once (a *step*: the depth controller's
reference model flies it at the vehicle's vertical speed and acceleration limits) or at
``rate_i`` [m/s] (a *ramp*), then stays there. :meth:`DepthPlanConfig.reference` gives
(depth_ref [m], rate_ref [m/s, positive down]). An empty plan is a surface vehicle (the
default: every surface mission unchanged). The load-time checks of a plan against the
vehicle and the ranging geometry are ``control.depth_checks.check_depth_plan``.
"""

from __future__ import annotations

import math

from pydantic import Field, field_validator, model_validator

from medusa_onboard.common.config import Model


class DepthSegment(Model):
    """One segment of the depth plan."""

    at: float = Field(ge=0, description="plan-clock time at which the segment begins [s]")
    depth: float = Field(
        description="depth of the segment [m, positive down]; \"surface\" = 0. Bounds "
        "(0..max_depth) are checked at load with their reason (check_depth_plan)")
    rate: float | None = Field(
        None, gt=0,
        description="vertical rate of the ramp to `depth` [m/s]; none = a step (flown by "
        "the depth controller's reference model at the vehicle's limits)")

    @field_validator("depth", mode="before")
    @classmethod
    def _surface_word(cls, v: object) -> object:
        """The word "surface" (any case) is depth 0."""
        if isinstance(v, str) and v.strip().lower() == "surface":
            return 0.0
        return v


class DepthPlanConfig(Model):
    """The mission's depth plan (``[[follower.core.depth.plan]]``), empty = surface vehicle."""

    plan: list[DepthSegment] = Field(
        default_factory=list,
        description="segments in increasing `at`; empty = the follower stays at the surface")

    @model_validator(mode="after")
    def _increasing(self) -> DepthPlanConfig:
        for i in range(1, len(self.plan)):
            if not self.plan[i].at > self.plan[i - 1].at:
                raise ValueError(
                    f"plan.{i}.at: {self.plan[i].at:g} s must be after the previous "
                    f"segment's {self.plan[i - 1].at:g} s (segments in time order)")
        return self

    @property
    def dives(self) -> bool:
        """Whether the plan goes below the surface at all (False: every depth feature off)."""
        return any(s.depth > 0.0 for s in self.plan)

    def reference(self, t_plan: float) -> tuple[float, float]:
        """(depth_ref [m], rate_ref [m/s, positive down]) at plan time ``t_plan`` [s].

        Before the first segment (and for an empty plan) the surface, (0, 0). A step gives
        its depth with rate 0 from its ``at`` on; a ramp moves at +-rate from the depth the
        reference had at its ``at`` until it reaches its depth (rate 0 from then).
        """
        z = 0.0
        w = 0.0
        for i, seg in enumerate(self.plan):
            if t_plan < seg.at:
                break
            nxt = self.plan[i + 1].at if i + 1 < len(self.plan) else math.inf
            tau = min(t_plan, nxt) - seg.at  # time spent in this segment [s]
            dz = seg.depth - z
            if seg.rate is None or dz == 0.0 or seg.rate * tau >= abs(dz):
                z, w = seg.depth, 0.0
            else:
                z += math.copysign(seg.rate * tau, dz)
                w = math.copysign(seg.rate, dz) if t_plan < nxt else 0.0
        return z, w

    def deepest(self) -> float:
        """The deepest depth the plan reaches [m] (0 for an empty plan)."""
        return max((s.depth for s in self.plan), default=0.0)
