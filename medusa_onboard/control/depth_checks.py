"""Load-time checks of a depth plan against the vehicle and the ranging geometry (pure).

:func:`check_depth_plan` returns every problem as (dotted key, reason); the mission loader
turns the first into a ``ConfigError`` (file, key, reason). Depth z [m] positive down. The
plan is any object with a ``plan`` list of segments carrying ``at`` [s], ``depth`` [m] and
``rate`` [m/s or None] (``guidance.depth_plan.DepthPlanConfig``; a protocol here because
the control and guidance floors do not import each other).

Checks, each with its reason:

- depth negative (above the surface), or deeper than the depth limit less its margin: the
  limit is the lower of the mission's ``max_depth`` and the hull's rated ``Heave.max_depth``;
  the depth supervisor holds the reference ``margin`` above it and surfaces the vehicle when
  a reading passes it, so a plan deeper than that could never be flown;
- a ramp faster than the vehicle can move: its rate above the lower of the depth
  controller's ``w_max`` and the terminal vertical speed at ``thrust_fraction`` of full
  thrust (:func:`~medusa_onboard.control.depth_control.vertical_speed`: 0.43 m/s down,
  0.48 m/s up at 80 % for the defaults); the rest of the thrust is the feedback's;
- a change the vehicle cannot make in time: the next segment begins before the change of
  this one is flown (a ramp: |dz| / rate; a step: the reference model's time at ``w_max``
  and ``a_max``, |dz| / w_max + w_max / a_max, or 2 sqrt(|dz| / a_max) when it never
  reaches w_max);
- a triangle the geometry cannot give at that depth: with the horizontal side d [m] and
  the vertical offset dz = depth - leader_transducer_depth (the follower's transducer taken
  at its depth reading), the horizontal range h = d of the slant range r = hypot(d, dz)
  must keep h / r >= ``min_slant_ratio`` (0.5: dh/dr = r / h, the ranging noise amplified
  at most twice, i.e. dz <= sqrt(3) d = 22.5 m for d = 13 m; deeper, the horizontal error
  grows without bound as h / r -> 0, and a depth error enters as dz / h).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

from pydantic import Field

from medusa_onboard.common.config import Model
from medusa_onboard.control.depth_control import DepthControlGains, vertical_speed
from medusa_onboard.control.vehicle_model import VehicleModel


class SegmentLike(Protocol):
    at: float
    depth: float
    rate: float | None


class PlanLike(Protocol):
    @property
    def plan(self) -> Sequence[SegmentLike]: ...


class DepthLimits(Model):
    """Depth limits of a mission (one place: the load checks and the depth supervisor)."""

    max_depth: float | None = Field(
        None, gt=0,
        description="the mission's depth limit [m]; none = the hull's rated Heave.max_depth "
        "(the lower of the two applies)")
    margin: float = Field(
        1.0, ge=0,
        description="the reference is held this far above the limit [m], and a plan must "
        "stay above limit - margin: 7 x the 0.14 m worst tracking error measured with a 4 N "
        "buoyancy error (tests/test_depth_control.py)")
    thrust_fraction: float = Field(
        0.8, gt=0, le=1,
        description="a ramp must be flyable at this fraction of full thrust: the rest is "
        "left to the feedback (currents, buoyancy error)")
    min_slant_ratio: float = Field(
        0.5, gt=0, lt=1,
        description="least h / r of the follower-leader slant range: its noise amplified at "
        "most 1 / min_slant_ratio times in the horizontal triangle")

    def limit(self, model: VehicleModel) -> float:
        """The depth limit that applies [m]: the mission's, never deeper than the hull's."""
        hull = model.heave.max_depth
        return hull if self.max_depth is None else min(self.max_depth, hull)


def step_time(dz: float, gains: DepthControlGains) -> float:
    """Time [s] the depth reference model takes to fly a step of |dz| [m] (rest to rest at
    w_max and a_max; the final approach's tail not counted)."""
    w, a, s = gains.w_max, gains.a_max, abs(dz)
    if s >= w * w / a:
        return s / w + w / a
    return 2.0 * math.sqrt(s / a)


def check_depth_plan(
    plan: PlanLike,
    model: VehicleModel,
    d: float,
    leader_transducer_depth: float,
    limits: DepthLimits,
    gains: DepthControlGains | None = None,
    prefix: str = "follower.core.depth",
) -> list[tuple[str, str]]:
    """Every problem of ``plan`` as (dotted key, reason) (module doc); [] = flyable.

    ``d`` [m] the formation's horizontal side, ``leader_transducer_depth`` [m] the depth of
    the leaders' transducers, ``gains`` the depth controller's (default gains if None).
    """
    gains = gains or DepthControlGains()
    out: list[tuple[str, str]] = []
    lim = limits.limit(model)
    deepest = lim - limits.margin
    speed = {
        down: min(gains.w_max, vertical_speed(model, limits.thrust_fraction, down))
        for down in (True, False)
    }
    segs = list(plan.plan)
    z_prev = 0.0
    for i, seg in enumerate(segs):
        key = f"{prefix}.plan.{i}"
        dz = seg.depth - z_prev
        if seg.depth < 0.0:
            out.append((f"{key}.depth", f"{seg.depth:g} m is above the surface (depth is "
                        "positive down, \"surface\" = 0)"))
        elif seg.depth > deepest:
            out.append((f"{key}.depth", f"{seg.depth:g} m is deeper than the depth limit "
                        f"{lim:g} m less its margin {limits.margin:g} m ({deepest:g} m)"))
        if seg.rate is not None and dz != 0.0 and seg.rate > speed[dz > 0.0]:
            way = "dive" if dz > 0.0 else "rise"
            out.append((f"{key}.rate", f"{seg.rate:g} m/s is faster than the vehicle can "
                        f"{way} ({speed[dz > 0.0]:.2f} m/s: the lower of the controller's "
                        f"w_max and the speed at {limits.thrust_fraction:.0%} thrust)"))
        if i + 1 < len(segs) and dz != 0.0:
            need = abs(dz) / seg.rate if seg.rate is not None else step_time(dz, gains)
            have = segs[i + 1].at - seg.at
            if have < need:
                out.append((f"{prefix}.plan.{i + 1}.at", f"begins {have:g} s after segment "
                            f"{i}, whose change of {dz:+g} m takes {need:.0f} s"))
        dz_leader = seg.depth - leader_transducer_depth
        ratio = d / math.hypot(d, dz_leader) if d > 0.0 else 0.0
        if ratio < limits.min_slant_ratio:
            out.append((f"{key}.depth", f"{seg.depth:g} m: the leaders' transducers at "
                        f"{leader_transducer_depth:g} m and the side d = {d:g} m give "
                        f"h / r = {ratio:.3f}, under {limits.min_slant_ratio:g} (the "
                        f"range noise amplified {1.0 / max(ratio, 1e-9):.1f} x in the "
                        "horizontal triangle)"))
        z_prev = seg.depth
    return out
