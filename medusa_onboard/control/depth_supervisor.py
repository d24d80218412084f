"""The follower's depth supervisor: when to dive, hold, and surface (pure state machine, no
I/O, no clock: time is an argument).

The follower calls :meth:`DepthSupervisor.update` every tick with the time t [s], its mode
(``roles.modes.Mode``'s value), whether the formation was acquired, its time in ``lost``
[s], the depth reading [m, positive down; None = no valid reading], the end of the mission,
whether the formation is paused, and the depth loop's last state (``DepthControl``: its
``err``, ``saturated`` and ``w_d``). It answers a :class:`DepthCommand`: fly the depth
controller to (depth_ref, rate_ref), or vertical thrusters *off*; with a reason on each
change (for modes.csv and a STATUSTEXT). The follower runs ``DepthControl.step`` only on
"fly" and calls its ``reset`` on "off" (the next dive starts from the reading); on a tick
without a valid reading (shorter than ``sensor_lost_after``) it keeps the last command.

States (:class:`DepthState`): ``surface`` (off: before the dive, or at the surface after an
ascent), ``dive`` (the plan, its clock running), ``hold`` (the plan's clock frozen: its
reference held), ``ascend`` (flown to depth 0 at the controller's w_max, then ``surface``),
``float_up`` (off for good after a sensor fault or thrusters too weak to go down: the
buoyancy brings it up). A hold freezes the plan's clock: a ramp stops where it is, a step
already begun is finished (it is one instant of the plan). An ascent, once begun, goes on
to the surface.

Surfacing is of two kinds, chosen by what can still be trusted. With a valid depth reading
and working thrusters (abort, lost too long, end of mission, depth limit) it is a
*controlled ascent*: at 0.3 m/s it takes 50 s from 15 m instead of 230 s on the buoyancy
(0.065 m/s), and the controller slows it before the surface. When the depth reading or a
vertical thruster is too weak to take it down, the thrusters go *off*: a loop on a wrong
reading can push the vehicle down, and a weak thruster only fights the way up, while the
+4 N of buoyancy needs no sensor and no software. Thrusters that cannot hold the vehicle
*up* (it is deeper than its reference, the command saturated upwards: a heavy payload, a
downwelling) keep pushing up in a controlled ascent: off, it would sink faster. A reading
beyond the hull's rated depth is implausible only as the first one: later readings must be
continuous (the rate check), so the vehicle passes the depth limit first, which is an
ascent. A depth limit reached is an ascent, not a hold above: the
reference is already held ``DepthLimits.margin`` above the limit, so a reading past it
means the loop failed by more than the margin (a current, a lost thruster) and cannot be
trusted to hold there either. The dive is resumed only after a ``lost`` ascent, once the
follower is ``in_formation`` again (at the surface it still ranges); every other ascent
and fault is final for the mission.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, Protocol

from pydantic import Field

from medusa_onboard.common.config import Model
from medusa_onboard.control.depth_checks import DepthLimits
from medusa_onboard.control.vehicle_model import VehicleModel

_OFF = "vertical thrusters off, rising on the buoyancy"
_AT_SURFACE = "at the surface: vertical thrusters off"

FOLLOWING = frozenset({"acquiring", "in_formation", "degraded", "recovering"})
"""Modes in which the formation law runs: the plan's clock runs (unless paused)."""


class DepthState(enum.Enum):
    SURFACE = "surface"
    DIVE = "dive"
    HOLD = "hold"
    ASCEND = "ascend"
    FLOAT_UP = "float_up"


class PlanLike(Protocol):
    """What the supervisor reads of the depth plan (``guidance.depth_plan.DepthPlanConfig``;
    a protocol: the control and guidance floors do not import each other)."""

    @property
    def dives(self) -> bool: ...

    def reference(self, t_plan: float) -> tuple[float, float]: ...


class LoopLike(Protocol):
    """What the supervisor reads of the depth loop (``DepthControl`` after its step)."""

    err: float
    saturated: bool
    w_d: float


@dataclass(frozen=True)
class DepthCommand:
    """One tick's answer. ``fly``: run the depth controller to ``depth_ref`` [m] moving at
    ``rate_ref`` [m/s]; else the vertical thrusters off. ``reason`` on a change, else None."""

    state: DepthState
    fly: bool
    depth_ref: float
    rate_ref: float
    reason: str | None


class DepthSupervisorConfig(Model):
    """When the follower dives and surfaces (``[follower.core.depth.supervisor]``)."""

    dive_after: Literal["acquired", "start"] = Field(
        "acquired",
        description="dive once the formation is acquired (the triangle is known before the "
        "slant ranges change it), or at the start of the mission")
    surface_after_lost: float = Field(
        60.0, ge=0,
        description="in lost, the depth is held this long [s], then a controlled ascent: "
        "gaps of 12-25 s come back at no cost, and lost 60 s (reacquire_after) its estimate "
        "says nothing any more while at the surface it is seen and ranges on")
    surface_band: float = Field(
        0.5, gt=0,
        description="a reading this shallow [m] is at the surface: thrusters off, the "
        "buoyancy holds it there (a loop at z = 0 fights the waves)")
    sensor_lost_after: float = Field(
        2.0, gt=0,
        description="no valid depth reading this long [s] = sensor lost (20 readings at 10 "
        "Hz; flying blind that long moves it at most 0.6 m)")
    stuck_after: float = Field(
        10.0, gt=0,
        description="a reading within stuck_band this long while commanded to move [s] = "
        "stuck (at stuck_rate_min the vehicle moves 1 m in that time)")
    stuck_band: float = Field(
        0.05, gt=0, description="the sensor's noise band [m] (a few cm)")
    frozen_band: float = Field(
        0.001, ge=0,
        description="readings all within this [m] for stuck_after while the loop flies = "
        "stuck, commanded to move or not: a live pressure sensor's noise (2 cm), the waves "
        "and the vehicle's own motion move it by more (a frozen reading on a held depth "
        "would let the loop's integrator take the vehicle down unseen)")
    stuck_rate_min: float = Field(
        0.1, gt=0,
        description="commanded vertical speed (the reference model's w_d) from which a "
        "reading must change [m/s]")
    jump_rate_max: float = Field(
        1.0, gt=0,
        description="a reading moving faster than this [m/s] (plus jump_noise) is "
        "implausible: 1.7 x the 0.59 m/s the vehicle dives at full thrust")
    jump_noise: float = Field(
        0.1, ge=0, description="noise allowance of the rate check per reading [m]")
    thrust_err_bound: float = Field(
        1.0, gt=0,
        description="a depth error over this [m] with the command saturated means the "
        "thrusters cannot hold (the loop tracks to 0.14 m)")
    thrust_fault_after: float = Field(
        20.0, gt=0,
        description="for this long [s] (longer than any saturation of a flown step)")


class DepthSupervisor:
    """The state machine of the module doc, on the depth plan ``plan``
    (``reference(t_plan) -> (depth_ref, rate_ref)``). A plan that never goes below the
    surface (the empty default) or None: a surface vehicle, always off, no reason ever."""

    def __init__(
        self,
        config: DepthSupervisorConfig,
        limits: DepthLimits,
        model: VehicleModel,
        plan: PlanLike | None,
    ) -> None:
        self.config = config
        self.limit = limits.limit(model)
        self.hold_above = self.limit - limits.margin
        self.rated = model.heave.max_depth
        self._ref: Callable[[float], tuple[float, float]] | None = (
            plan.reference if plan is not None and plan.dives else None)
        self.state = DepthState.SURFACE
        self.t_plan = 0.0
        self._dived = False
        self._final = False  # an ascent that ends the dive for the mission
        self._t_prev: float | None = None
        self._t_first = 0.0
        self._t_valid: float | None = None  # time of the last valid reading
        self._z_valid: float | None = None
        self._stuck_anchor: tuple[float, float] | None = None  # (t, z)
        self._frozen_anchor: tuple[float, float] | None = None  # (t, z)
        self._sat_since: float | None = None
        self._last: tuple[DepthState, bool] = (DepthState.SURFACE, False)

    # ---------------------------------------------------------------- checks
    def _sensor_fault(self, t: float, z: float | None, loop: LoopLike | None) -> str | None:
        """The reason of a depth-sensor fault at this reading, or None."""
        c = self.config
        if z is None or not math.isfinite(z):
            since = self._t_valid if self._t_valid is not None else self._t_first
            return (f"depth sensor lost: no valid reading for {t - since:.1f} s"
                    if t - since >= c.sensor_lost_after else None)
        first = self._z_valid is None  # later readings are continuous (the rate check)
        if z < -c.surface_band or (first and z > self.rated):
            return (f"depth sensor implausible: {z:.2f} m is outside 0..{self.rated:g} m "
                    "(the hull's rated depth)")
        if self._z_valid is not None and self._t_valid is not None:
            step = abs(z - self._z_valid)
            allowed = c.jump_rate_max * (t - self._t_valid) + c.jump_noise
            if step > allowed:
                return (f"depth sensor implausible: {self._z_valid:.2f} -> {z:.2f} m in "
                        f"{t - self._t_valid:.1f} s, faster than {c.jump_rate_max:g} m/s")
        flying = self.state in (DepthState.DIVE, DepthState.HOLD, DepthState.ASCEND)
        if not flying or loop is None:
            self._frozen_anchor = None
        elif self._frozen_anchor is None or abs(z - self._frozen_anchor[1]) > c.frozen_band:
            self._frozen_anchor = (t, z)
        elif t - self._frozen_anchor[0] >= c.stuck_after:
            return (f"depth sensor stuck: {z:.3f} m, within {c.frozen_band * 1000:g} mm for "
                    f"{t - self._frozen_anchor[0]:.1f} s (a live sensor's noise moves it)")
        moving = flying and loop is not None and abs(loop.w_d) >= c.stuck_rate_min
        if not moving:
            self._stuck_anchor = None
        elif self._stuck_anchor is None or abs(z - self._stuck_anchor[1]) > c.stuck_band:
            self._stuck_anchor = (t, z)
        elif t - self._stuck_anchor[0] >= c.stuck_after:
            return (f"depth sensor stuck: {z:.2f} m within {c.stuck_band:g} m for "
                    f"{t - self._stuck_anchor[0]:.1f} s while commanded to move")
        return None

    def _thruster_fault(self, t: float, loop: LoopLike | None) -> str | None:
        c = self.config
        flying = self.state in (DepthState.DIVE, DepthState.HOLD, DepthState.ASCEND)
        if not (flying and loop is not None and loop.saturated
                and abs(loop.err) > c.thrust_err_bound):
            self._sat_since = None
            return None
        if self._sat_since is None:
            self._sat_since = t
        if t - self._sat_since >= c.thrust_fault_after:
            return (f"vertical thrusters cannot hold depth: error {loop.err:+.2f} m with the "
                    f"command saturated for {t - self._sat_since:.0f} s")
        return None

    # ---------------------------------------------------------------- the tick
    def update(
        self,
        t: float,
        mode: str | enum.Enum,
        acquired: bool,
        time_in_lost: float,
        depth: float | None,
        end: bool = False,
        paused: bool = False,
        loop: LoopLike | None = None,
    ) -> DepthCommand:
        """One tick (module doc). ``mode`` a ``Mode`` value ("in_formation", ...),
        or the ``Mode`` itself, ``time_in_lost`` [s] (0 when not lost), ``paused``: the
        formation holds (a leader pause, the degraded hold)."""
        if isinstance(mode, enum.Enum):
            mode = str(mode.value)
        if self._t_prev is None:
            self._t_first = t
        dt = 0.0 if self._t_prev is None else max(0.0, t - self._t_prev)
        self._t_prev = t
        if self._ref is None:  # no plan: a surface vehicle
            return DepthCommand(DepthState.SURFACE, False, 0.0, 0.0, None)
        reason = self._decide(t, mode, acquired, time_in_lost, depth, end, paused, loop)
        if self.state is DepthState.DIVE and self._last[0] is DepthState.DIVE:
            self.t_plan += dt
        if depth is not None and math.isfinite(depth) and self.state is not DepthState.FLOAT_UP:
            self._t_valid, self._z_valid = t, depth
        z_ref, w_ref = 0.0, 0.0
        if self.state in (DepthState.DIVE, DepthState.HOLD):
            z_ref, w_ref = self._ref(self.t_plan)
            if self.state is DepthState.HOLD:
                w_ref = 0.0
            if z_ref >= self.hold_above:
                z_ref, w_ref = self.hold_above, 0.0
        fly = self.state in (DepthState.DIVE, DepthState.HOLD, DepthState.ASCEND)
        if fly and z_ref <= 0.0 and depth is not None and depth <= self.config.surface_band:
            if self.state is DepthState.ASCEND:
                self.state, self._dived = DepthState.SURFACE, False
                reason = reason or _AT_SURFACE
            fly = False  # at the surface the buoyancy holds it
        if (self.state, fly) != self._last and reason is None:
            reason = ("plan at the surface: vertical thrusters off" if not fly
                      else f"plan below the surface: depth {z_ref:.1f} m")
        changed = (self.state, fly) != self._last
        self._last = (self.state, fly)
        return DepthCommand(self.state, fly, z_ref, w_ref, reason if changed else None)

    def _decide(
        self, t: float, mode: str, acquired: bool, time_in_lost: float,
        depth: float | None, end: bool, paused: bool, loop: LoopLike | None,
    ) -> str | None:
        """Set ``self.state`` for this tick; the reason of a change of state, else None."""
        c = self.config
        old = self.state
        if old is DepthState.FLOAT_UP:
            return None
        fault = self._sensor_fault(t, depth, loop)
        if fault is not None:
            self.state = DepthState.FLOAT_UP
            return f"{fault}: {_OFF}"
        fault = self._thruster_fault(t, loop)
        if fault is not None and loop is not None and loop.err > 0.0:  # too shallow
            self.state = DepthState.FLOAT_UP
            return f"{fault}: {_OFF}"
        if fault is not None and old is not DepthState.ASCEND:  # too deep: full thrust up
            self._final, self.state = True, DepthState.ASCEND
            return f"{fault}: controlled ascent"
        if self._final:
            return None
        ascent = None
        if depth is not None and depth > self.limit:
            ascent = f"depth {depth:.2f} m beyond the limit {self.limit:g} m"
        elif mode == "abort":
            ascent = "abort"
        elif end:
            ascent = "end of the mission"
        if ascent is not None:
            self._final = True
            up = depth is not None and depth <= c.surface_band
            self.state = DepthState.ASCEND if self._dived and not up else DepthState.SURFACE
            if not self._dived:
                return f"{ascent}: no dive"
            return f"{ascent}: " + (_AT_SURFACE if up else "controlled ascent")
        if mode == "lost" and time_in_lost >= c.surface_after_lost:
            if old in (DepthState.DIVE, DepthState.HOLD):
                self.state = DepthState.ASCEND
                return f"lost for {time_in_lost:.0f} s: controlled ascent"
            return None
        if old in (DepthState.ASCEND, DepthState.SURFACE) and self._dived:
            return None  # a lost ascent goes on to the surface
        if old is DepthState.SURFACE:
            again = self.t_plan > 0.0
            if again and mode == "in_formation":
                self.state, self._dived = DepthState.DIVE, True
                return f"in formation again: the dive resumes at plan time {self.t_plan:.0f} s"
            start = c.dive_after == "start" or acquired
            if not again and start and (mode in FOLLOWING or c.dive_after == "start"):
                self.state, self._dived = DepthState.DIVE, True
                why = "mission start" if c.dive_after == "start" else "formation acquired"
                return f"{why}: dive"
            return None
        running = (mode in FOLLOWING or (c.dive_after == "start" and mode == "waiting"))
        self.state = DepthState.DIVE if running and not paused else DepthState.HOLD
        if self.state is not old:
            return (f"{mode}{', paused' if paused else ''}: depth held, plan clock frozen"
                    if self.state is DepthState.HOLD else f"{mode}: plan clock runs")
        return None
