"""The follower's vertical: its depth plan, depth loop and depth supervisor, and the
vertical offset of each range it measures.

``[follower.core.depth]`` (:class:`DepthConfig`): the plan (``[[follower.core.depth.plan]]``
segments, :mod:`medusa_onboard.guidance.depth_plan`; none = a surface vehicle, and every
depth feature is off), the loop's gains (:mod:`medusa_onboard.control.depth_control`), the
supervisor (:mod:`medusa_onboard.control.depth_supervisor`: when to dive, hold, ascend or
let the buoyancy bring it up) and the limits (:mod:`medusa_onboard.control.depth_checks`).
The transducer depths come from the mission's ``[transducers]`` table.

Each tick :meth:`FollowerDepth.tick` gives the vertical thrusters' command [%, positive
pushes down] and, on a change of the supervisor's state, its reason (the follower logs it
in modes.csv beside its formation mode, prefixed ``depth:``). :meth:`FollowerDepth.
vertical` is the vertical offset of a range to a leader: the follower's transducer depth
(the last valid pressure reading plus ``transducer_offset``) minus the leader's, with the
sensor's variance; the estimators turn the slant range into the horizontal with it
(``slant_projection``: off = the surface assumption, every range taken as horizontal).
Depth positive down [m] everywhere; the surface is 0.
"""

from __future__ import annotations

import math

from pydantic import Field, model_validator

from medusa_onboard.common.config import Model
from medusa_onboard.control.depth_checks import DepthLimits
from medusa_onboard.control.depth_control import DepthControl, DepthControlGains
from medusa_onboard.control.depth_supervisor import (
    DepthSupervisor,
    DepthSupervisorConfig,
)
from medusa_onboard.control.vehicle_model import VehicleModel
from medusa_onboard.guidance.depth_plan import DepthPlanConfig, DepthSegment
from medusa_onboard.roles.estimate import SURFACE, Vertical


class DepthConfig(Model):
    """The follower's depth settings (module doc)."""

    plan: list[DepthSegment] = Field(
        default_factory=list,
        description="the depth plan's segments in increasing `at` (plan-clock seconds from "
        "the dive); empty = the follower stays at the surface")
    control: DepthControlGains = DepthControlGains()
    supervisor: DepthSupervisorConfig = DepthSupervisorConfig()
    limits: DepthLimits = DepthLimits()
    slant_projection: bool = Field(
        True, description="turn each slant range into the horizontal with the vertical "
        "offset (false: the surface assumption, ranges taken as horizontal)")
    sensor_sigma: float = Field(
        0.02, ge=0, description="std of the depth reading [m]: the vertical offset's in the "
        "slant model")
    leader_transducer_depth: float = Field(
        0.0, ge=0, description="depth of the leaders' transducers [m] (set from the "
        "mission's [transducers])")
    transducer_offset: float = Field(
        0.0, description="the follower's transducer below its pressure sensor [m] (set "
        "from the mission's [transducers])")

    @model_validator(mode="after")
    def _plan_in_order(self) -> DepthConfig:
        DepthPlanConfig(plan=self.plan)  # segments in time order (its validator says which)
        return self

    @property
    def plan_config(self) -> DepthPlanConfig:
        return DepthPlanConfig(plan=self.plan)

    @property
    def dives(self) -> bool:
        return self.plan_config.dives


class FollowerDepth:
    """The follower's vertical (module doc), for the vehicle ``model``."""

    def __init__(self, cfg: DepthConfig, model: VehicleModel) -> None:
        self.cfg = cfg
        self.plan = cfg.plan_config
        self.dives = self.plan.dives
        self.loop = DepthControl(cfg.control, model)
        self.supervisor = DepthSupervisor(cfg.supervisor, cfg.limits, model, self.plan)
        self.reading: float | None = None  # last valid depth reading [m]
        self.depth_ref = math.nan  # what the loop flies to [m], nan when off
        self.cmd = 0.0  # vertical command [%]
        self._t: float | None = None
        self._flying = False

    def vertical(self, leader: int) -> Vertical:
        """The vertical offset of a range to ``leader`` now: the plane (0) for a surface
        vehicle, with the projection off, or before any depth reading."""
        z = self.reading
        if not self.dives or not self.cfg.slant_projection or z is None:
            return SURFACE
        dz = z + self.cfg.transducer_offset - self.cfg.leader_transducer_depth
        return Vertical(dz, self.cfg.sensor_sigma ** 2)

    def tick(self, t: float, mode: object, acquired: bool, time_in_lost: float,
             depth: float | None, end: bool, paused: bool) -> str | None:
        """One control tick at ``t`` [s]: the supervisor, then the loop; ``self.cmd`` is
        the vertical command. The supervisor's reason on a change, else None."""
        dt = 0.0 if self._t is None else t - self._t
        self._t = t
        if depth is not None and math.isfinite(depth):
            self.reading = depth
        if not self.dives:
            return None
        cmd = self.supervisor.update(t, mode, acquired, time_in_lost, depth, end, paused,
                                     loop=self.loop if self._flying else None)
        if not cmd.fly:
            if self._flying:
                self.loop.reset()
            self._flying = False
            self.cmd, self.depth_ref = 0.0, math.nan
            return cmd.reason
        self.depth_ref = cmd.depth_ref
        if depth is not None and math.isfinite(depth) and dt > 0.0:
            self.cmd = self.loop.step(dt, cmd.depth_ref, cmd.rate_ref, depth)
            self._flying = True
        return cmd.reason  # no reading this tick: the last command held

    def depth_to_send(self) -> float | None:
        """The depth to tell the shore in the range ping: the last reading of a diving
        vehicle (None at the surface: a surface mission's frames stay as they were)."""
        return self.reading if self.dives else None
