"""The follower's configuration (:class:`FollowerConfig`): its switches, gains and tuning.

Variants behind switches (the paper's choices are the defaults):
- ``latency_compensation``: fuse a range at the midpoint of its exchange (back-dated)
  instead of when it arrives; the heading at the reply's transmission.
- ``heading_source = "ranges"``: the range-only estimator of II-D instead of the piggyback.
- ``estimator = "joint"``: one EKF of the follower's position relative to the leaders
  (:mod:`medusa_onboard.estimation.joint`) predicts z2_hat, z3_hat for the formation law,
  instead of the outlier filter and the two range filters (which it then bypasses). It
  always fuses a range at its exchange midpoint; its gate decides ``accepted`` in the range
  log. Needs the piggybacked heading and ``speed_prior`` (the planned formation speed).
  With ``robust_start`` (the default) the EKF starts at a robust batch fit of the first
  ranges (:mod:`medusa_onboard.estimation.start_fit`; ``accepted``: an inlier of it) once
  it is consistent and behind the baseline; until then the follower runs the start motion
  (:mod:`medusa_onboard.estimation.start_motion`, also while lost and coasting) instead of
  the law, and its mode cannot become in_formation.
- ``formation_heading = "path"``: psi_f_hat and the turn rate from the formation's
  progress along its planned centre path (:mod:`medusa_onboard.guidance.path_progress`,
  corrected by the piggybacked headings) instead of the heading filter, which stays the
  fallback while the progress is not synced. Needs the centre path (the plan gives it),
  the piggybacked heading and ``speed_prior``; meant for leaders that piggyback their
  path's heading (``piggyback = "path"``).
- ``current_feedforward``: steer the formation heading plus a crab angle against the water
  current: ``"joint"`` from the joint estimator's velocity bias, ``"leaders"`` the mean of
  the crab angles the leaders piggyback on their replies (``piggyback = "path"``; each
  used while younger than ``crab_max_age``), instead of holding a cross-current by a
  standing delta error (``"off"``, the paper).
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, field_validator, model_validator

from medusa_onboard.acoustics.scheme_config import RangingPlan
from medusa_onboard.common.config import Model, validate, with_value
from medusa_onboard.control.formation import FormationGains, SlotTarget
from medusa_onboard.control.inner_loops import InnerLoopGains
from medusa_onboard.control.slot_law import slot_target
from medusa_onboard.estimation.joint import JointConfig
from medusa_onboard.estimation.outlier import OutlierConfig
from medusa_onboard.estimation.owtt import OwttFilterConfig
from medusa_onboard.estimation.range_filter import CVFilterConfig
from medusa_onboard.estimation.start_fit import StartConfig
from medusa_onboard.guidance.path_progress import PathProgressConfig
from medusa_onboard.guidance.slots import position_from_ranges, slot_from_ranges
from medusa_onboard.roles.follower_depth import DepthConfig
from medusa_onboard.roles.guard import GuardConfig
from medusa_onboard.roles.modes import FollowerModeConfig

DEG = math.pi / 180.0


class FollowerConfig(Model):
    sysid: int = Field(1, ge=1, le=255)
    followers: tuple[int, ...] = Field(
        (1,), min_length=1, description="the fleet's followers in the channel's order, this "
        "one among them (set by the plan from [fleet])")
    d: float = Field(13.0, gt=0, description="side of the triangle: the leaders' baseline [m]")
    slot: tuple[float, float] | None = Field(
        None, description="desired horizontal ranges (r2, r3) [m] to the port and starboard "
        "leaders at d; None = (d, d), the paper's triangle (set by the plan from [fleet])")
    heading_source: Literal["piggyback", "ranges"] = "piggyback"
    estimator: Literal["ranges", "joint", "owtt"] = Field(
        "ranges",
        description="what gives z2_hat, z3_hat: 'ranges' = outlier filter and one range "
        "filter per leader (the paper), 'joint' = the joint EKF of the follower's position, "
        "'owtt' = the EKF of its position and clock on one-way pseudo-ranges (needs "
        "ranging.scheme 'owtt', and that scheme needs it)",
    )
    formation_heading: Literal["filter", "path"] = Field(
        "filter",
        description="what gives psi_f_hat and the turn rate: 'filter' = the heading filter "
        "on the piggybacked headings (the paper), 'path' = the formation's progress along "
        "the planned centre path, corrected by them",
    )
    current_feedforward: Literal["off", "joint", "leaders"] = Field(
        "off",
        description="steer the formation heading plus a crab angle against the water "
        "current instead of leaving it to a standing delta error: 'off' (the paper), "
        "'joint' = -asin(b_y / v_f) from the cross-formation velocity bias b_y of the joint "
        "estimator (needs estimator 'joint'), 'leaders' = the mean of the crab angles the "
        "leaders piggyback (piggyback 'path'; those younger than crab_max_age); true and "
        "false are read as 'joint' and 'off'",
    )
    crab_max_age: float = Field(
        30.0, gt=0,
        description="current_feedforward 'leaders' uses a leader's last crab angle while "
        "its reply is at most this old [s]; 0 crab when neither is",
    )
    current_time_constant: float = Field(
        120.0, gt=0,
        description="the current feed-forward uses the bias low-passed in NED with this "
        "time constant [s] (a steady current; the estimator's noise averaged out)",
    )
    max_crab_deg: float = Field(
        30.0, gt=0, lt=90, description="limit of the current feed-forward's crab angle [deg]"
    )
    latency_compensation: bool = False
    speed_prior: float | None = Field(
        None, gt=0, description="planned formation speed [m/s], set from the mission plan"
    )
    use_speed_prior: bool = Field(
        False, description="start the speed integrator xi at speed_prior instead of xi_initial"
    )
    stale_after: float = Field(
        math.inf, gt=0,
        description="coast with the formation while a range is older than this [s] (joint "
        "estimator: while the newest of both leaders is, or a leader's whose last ranges "
        "were rejected); inf = always act on the filters' prediction (the paper)",
    )
    ranging: RangingPlan = RangingPlan()
    range_filter: CVFilterConfig = CVFilterConfig()
    heading_filter: CVFilterConfig = CVFilterConfig(
        process_noise=(2.0 * DEG) ** 2, measurement_sigma=3.0 * DEG, initial_rate_sigma=2.0 * DEG
    )
    outlier: OutlierConfig = OutlierConfig()
    joint: JointConfig = JointConfig()
    owtt: OwttFilterConfig = Field(
        OwttFilterConfig(), description="estimator 'owtt' (its sound_speed is "
        "ranging.sound_speed's: set there)")
    robust_start: StartConfig = StartConfig()
    path_progress: PathProgressConfig = PathProgressConfig()
    formation: FormationGains = FormationGains()
    inner_loops: InnerLoopGains = InnerLoopGains()
    modes: FollowerModeConfig = FollowerModeConfig()
    guard: GuardConfig = GuardConfig()
    depth: DepthConfig = DepthConfig()
    start_on_command: bool = Field(
        False, description="stay in waiting until the ground station's start command "
        "(false: leave it at the first range)",
    )
    leaders_pause_after: float | None = Field(
        None, ge=0, description="the leaders pause on their path once the follower has "
        "been lost this long [s]; None = they never pause (set by the plan from "
        "leaders.core)",
    )
    leaders_pause_after_degraded: float | None = Field(
        None, ge=0, description="the leaders pause once the follower has been degraded "
        "this long [s], and the follower holds still; None = neither (set by the plan from "
        "leaders.core.pause_after_degraded)",
    )

    @field_validator("current_feedforward", mode="before")
    @classmethod
    def _feedforward_of_bool(cls, v: object) -> object:
        """The switch was a bool before 'leaders': true = 'joint', false = 'off'."""
        if isinstance(v, bool):
            return "joint" if v else "off"
        return v

    @model_validator(mode="after")
    def _switch_needs(self) -> FollowerConfig:
        if self.sysid not in self.followers:
            raise ValueError(f"sysid {self.sysid} is not one of followers {self.followers}")
        if self.slot is not None:
            slot_from_ranges("slot", *self.slot, self.d)  # ValueError: no such point
            if self.heading_source == "ranges":
                raise ValueError("heading_source 'ranges' assumes the paper's triangle: a "
                                 "slot needs 'piggyback'")
        if (self.estimator == "owtt") != (self.ranging.scheme == "owtt"):
            raise ValueError(f"estimator {self.estimator!r} with ranging.scheme "
                             f"{self.ranging.scheme!r}: 'owtt' goes with 'owtt' (only its "
                             "estimator uses one-way pseudo-ranges)")
        if "sound_speed" in self.owtt.model_fields_set and (
                self.owtt.sound_speed != self.ranging.sound_speed):
            raise ValueError("owtt.sound_speed is ranging.sound_speed: set it there once")
        for name, on in ((f"estimator {self.estimator!r}", self.estimator in ("joint", "owtt")),
                         ("formation_heading 'path'", self.formation_heading == "path")):
            if not on:
                continue
            if self.heading_source != "piggyback":
                raise ValueError(f"{name} needs heading_source 'piggyback'")
            if self.speed_prior is None:
                raise ValueError(f"{name} needs speed_prior (the planned formation speed; a "
                                 "mission plan sets it)")
        if self.estimator in ("joint", "owtt") and len(self.ranging.leaders) < 2:
            raise ValueError(f"estimator {self.estimator!r} needs two leaders")
        if self.current_feedforward == "joint" and self.estimator != "joint":
            raise ValueError("current_feedforward 'joint' needs estimator 'joint' (its "
                             "velocity bias)")
        if self.current_feedforward == "leaders" and self.heading_source != "piggyback":
            raise ValueError("current_feedforward 'leaders' needs heading_source 'piggyback' "
                             "(the crab angle rides on the replies whose heading it uses)")
        return self

    # -- the slot -------------------------------------------------------------------------
    @property
    def goal(self) -> tuple[float, float] | None:
        """The slot's position (x, y) [m, formation frame: x along the formation heading
        from the leaders' midpoint, y to starboard]; None: the paper's apex
        ``(-sqrt(3)/2 d, 0)``, which the estimators compute as before, bit for bit."""
        return None if self.slot is None else position_from_ranges(*self.slot, self.d)

    @property
    def slot_target(self) -> SlotTarget | None:
        """The slot for the formation law with its decoupling (None: the paper's
        triangle)."""
        goal = self.goal
        if goal is None or self.slot is None:
            return None
        return slot_target(self.slot[0], self.slot[1], -goal[0], goal[1], self.d)

    def with_side(self, d: float) -> FollowerConfig:
        """This configuration with the side ``d`` [m] (the operator's ``set d``): a slot's
        ranges scale with it (its shape kept); the paper's stays (d, d). ConfigError when
        ``d`` is out of bounds."""
        if self.slot is None or not (0.0 < d < math.inf):
            return with_value(self, "d", d)  # the paper's slot, or d's own refusal
        k = d / self.d
        data = {**self.model_dump(), "d": d, "slot": (self.slot[0] * k, self.slot[1] * k)}
        return validate(FollowerConfig, data, "set")
