"""The follower's modes: an explicit, pure state machine (no I/O, no clock; time is an
argument).

Modes (:class:`Mode`, stable lowercase values as logged in ``modes.csv``):

- ``waiting``: no range used yet from either leader; thrusters off.
- ``acquiring``: ranges coming, not yet in formation; the formation law runs.
- ``in_formation``: the estimated errors |eps_hat| and |delta_hat| stayed within
  ``in_formation_tol`` for ``in_formation_hold``, both leaders heard; the formation law
  runs.
- ``degraded``: one leader's ranges are stale (none used for more than ``degraded_after``);
  the formation law runs on what remains, its speed reference capped at
  ``degraded_speed_factor`` times the planned formation speed (no sprint on one leader's
  ranges). With ``hold_after_degraded`` (the plan sets it from the leaders'
  ``pause_after_degraded``: they pause then) the follower *holds* once degraded that long
  (:meth:`FollowerModes.holding`: thrusters off, ranging goes on, still ``degraded`` on its
  pings), so that one leader's ranges never steer it for long: along the unheard leader's
  direction its estimate only dead-reckons. Leaving degraded from a hold restarts the
  range ages like leaving ``lost``.
- ``lost``: neither leader's range used for more than ``lost_after``, or the estimator's
  position sigma above ``lost_sigma`` (joint estimator only); ``lost_action``: ``coast``
  (the formation law goes on, on the estimator's dead reckoning, for at most
  ``lost_hold_max``, then thrusters off), ``hold_heading`` (the formation's heading at
  ``lost_speed`` for at most ``lost_hold_max``, then thrusters off) or ``stop`` (thrusters
  off at once): the follower never runs away. Ranging
  goes on, and its pings carry the mode to the leaders.
- ``recovering``: ranges back after ``lost`` or ``degraded``, not yet in formation; the
  formation law runs.
- ``abort``: terminal, thrusters off for good; by :meth:`FollowerModes.abort` (an external
  command) or after ``abort_after_lost`` in ``lost``.
- ``hold``: commanded (:meth:`FollowerModes.hold`): thrusters off, ranging goes on, no
  automatic transition; :meth:`FollowerModes.resume` leaves it for ``recovering``
  (``waiting`` when no range was used before the hold); ``abort`` still works.

With ``started = False`` (``start_on_command``) the follower stays in ``waiting``, whatever
the ranges, until :meth:`FollowerModes.start`.

Transitions, checked in this order at each :meth:`FollowerModes.update` (at most one per
update; every one has a human reason):

- waiting -> acquiring: a first range of either leader (once started).
- lost -> abort: lost for more than ``abort_after_lost``.
- lost -> recovering: the lost condition no longer holds (a range came back, and the sigma
  is within ``lost_sigma``).
- acquiring, in_formation, degraded, recovering -> lost: the lost condition.
- acquiring, in_formation, recovering -> degraded: a leader stale.
- degraded -> in_formation: no leader stale any more (the stale one heard again) and the
  errors within ``in_formation_tol`` for ``in_formation_hold`` (the hold timer runs through
  ``degraded``); degraded -> recovering: no leader stale any more, the hold not met.
- acquiring, recovering -> in_formation: the errors within ``in_formation_tol`` for
  ``in_formation_hold`` and both leaders heard since the start of ranging or of recovering;
  the hold timer restarts whenever an error exceeds the tolerance (or is unknown) and on
  entering ``lost``.
- in_formation -> acquiring: an error above ``leave_formation_tol`` (or unknown).

Keys of :class:`FollowerModeConfig` (``[follower.core.modes]`` in a mission), defaults and
why: ``degraded_after`` 40 s (five ranging cycles of one leader: the bad channels of the
benchmarks lose up to four in a row), ``lost_after`` 12 s (three cycles of both leaders:
lost is reported within 15 s of the last range), ``lost_sigma`` 10 m (the joint estimator's
:meth:`~medusa_onboard.estimation.joint.JointRangeFilter.position_sigma`; no check without
it), ``in_formation_tol`` 3 m, ``in_formation_hold`` 20 s, ``leave_formation_tol`` 6 m,
``degraded_speed_factor`` 1.1, ``lost_action`` "coast" (a gap of 12-25 s, which the bad
channels of the benchmarks have, then costs nothing: the estimator bridges it; with
"hold_heading" it costs up to 3 m of eps or delta there), ``lost_speed`` none (= the
planned formation speed; 0.3 m/s without a plan; "hold_heading" holds the plan's heading at
the formation's predicted progress when the follower carries the plan, else the last
formation heading at the entry into lost), ``lost_hold_max`` 15 s (then thrusters off: with
``lost_after`` the follower moves about 27 s x 0.5 m/s = 13.5 m, plus 2-3 m gliding to rest,
from the last range to a stop),
``reacquire_after`` 60 s (lost that long: the estimator restarts from the next range, at
the goal, like at the start), ``abort_after_lost`` inf (never).

:data:`MODE_CODES`: the MEDUSA_FOLLOWER_MODE value of each mode (dialect ``medusa.xml``),
as sent in the status field of every range ping and as the HEARTBEAT custom_mode.

A leader's range age counts from its last used range, but never from before the start of
ranging (leaving ``waiting``) or of recovering (leaving ``lost``): a leader never heard since
then counts as silent from that instant, so one leader that never answers makes the
follower ``degraded`` after ``degraded_after``, and a range of one leader after ``lost``
does not leave the other one stale at once.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

from pydantic import Field, model_validator

from medusa_onboard.common.config import Model


class Mode(enum.Enum):
    """The follower's mode; the value is what logs carry."""

    WAITING = "waiting"
    ACQUIRING = "acquiring"
    IN_FORMATION = "in_formation"
    DEGRADED = "degraded"
    LOST = "lost"
    RECOVERING = "recovering"
    ABORT = "abort"
    HOLD = "hold"  # commanded by the ground station


MODE_CODES: dict[Mode, int] = {m: i for i, m in enumerate(Mode, start=1)}
"""Mode -> MEDUSA_FOLLOWER_MODE (1 waiting .. 7 abort, 8 hold; 0 = not reported)."""
MODE_OF_CODE: dict[int, Mode] = {c: m for m, c in MODE_CODES.items()}


class FollowerModeConfig(Model):
    """When the follower changes mode and what it does in ``degraded`` and ``lost``."""

    degraded_after: float = Field(
        40.0, gt=0,
        description="degraded when one leader's last used range is older than this [s]",
    )
    lost_after: float = Field(
        12.0, gt=0,
        description="lost when both leaders' last used ranges are older than this [s]",
    )
    lost_sigma: float = Field(
        10.0, gt=0,
        description="lost when the estimator's position sigma (worst axis) is above this "
        "[m]; joint estimator only (the per-leader range filters have no such figure)",
    )
    in_formation_tol: float = Field(
        3.0, gt=0,
        description="in formation when the estimated |eps_hat| and |delta_hat| stay within "
        "this [m] for in_formation_hold",
    )
    in_formation_hold: float = Field(
        20.0, ge=0,
        description="how long the estimated errors must stay within in_formation_tol [s]",
    )
    leave_formation_tol: float = Field(
        6.0, gt=0,
        description="in_formation -> acquiring when |eps_hat| or |delta_hat| exceeds this "
        "[m] (at least in_formation_tol: a hysteresis)",
    )
    degraded_speed_factor: float = Field(
        1.1, gt=0,
        description="in degraded the formation law's speed reference is capped at this "
        "times the planned formation speed [-]",
    )
    lost_action: Literal["coast", "hold_heading", "stop"] = Field(
        "coast",
        description="in lost: 'coast' = the formation law on dead reckoning, 'hold_heading' "
        "= the formation heading at lost_speed, each for at most lost_hold_max, then "
        "thrusters off; 'stop' = thrusters off at once",
    )
    lost_speed: float | None = Field(
        None, ge=0, description="speed reference of lost_action 'hold_heading' [m/s]; "
        "none = the planned formation speed (0.3 m/s without one)",
    )
    lost_hold_max: float = Field(
        15.0, ge=0, description="how long lost_action 'coast' or 'hold_heading' goes on "
        "before the thrusters go off [s]",
    )
    lost_travel_max: float = Field(
        15.0, ge=0, description="in lost, once lost_action is over, the thrusters are off "
        "(it glides) until the follower has moved this far since its last range (its own "
        "dead reckoning), then it brakes to rest [m]: 20 m asked, less 1-2 m of braking",
    )
    reacquire_after: float = Field(
        60.0, gt=0, description="lost for this long: the estimator starts afresh from the "
        "next range [s]",
    )
    abort_after_lost: float = Field(
        math.inf, gt=0,
        description="abort after this long in lost [s]; inf = never abort automatically",
    )

    @model_validator(mode="after")
    def _hysteresis(self) -> FollowerModeConfig:
        if self.leave_formation_tol < self.in_formation_tol:
            raise ValueError("leave_formation_tol must be at least in_formation_tol")
        return self


@dataclass(frozen=True)
class ModeInputs:
    """What one update looks at, plain values from the follower's estimates.
    ``range_age``: per leader sysid, the time since its last used range [s], None = never."""

    range_age: Mapping[int, float | None]
    sigma: float | None  # the estimator's position sigma [m], None = no such figure
    eps_hat: float  # estimated common-mode error [m], nan = unknown
    delta_hat: float  # estimated differential-mode error [m], nan = unknown
    consistent: bool = True  # the estimate passed the robust start's check (else never
    # in_formation: the estimated errors of an unchecked estimate say nothing)


@dataclass(frozen=True)
class Transition:
    """A change of mode (a :class:`Mode` or a :class:`~medusa_onboard.roles.leader_modes.
    LeaderMode`) at ``t`` [s]; ``old``
    is None for the initial mode."""

    t: float
    old: enum.Enum | None
    new: enum.Enum
    reason: str


class FollowerModes:
    """The state machine of the module docstring. Starts in ``waiting``; ``started`` False
    keeps it there until :meth:`start`."""

    def __init__(self, cfg: FollowerModeConfig, started: bool = True,
                 hold_after_degraded: float | None = None) -> None:
        self.cfg = cfg
        self.started = started
        self.hold_after_degraded = hold_after_degraded  # [s]; None = never hold
        self._ranged = False  # left waiting once (a range was used)
        self._mode = Mode.WAITING
        self._t_mode = math.nan  # when the current mode was entered [s]
        self._t_epoch = math.nan  # start of ranging or of recovering [s]
        self._t_small: float | None = None  # errors within in_formation_tol since [s]
        self._stale: tuple[int, ...] = ()  # leaders stale at the last update

    @property
    def mode(self) -> Mode:
        return self._mode

    def time_in_mode(self, t: float) -> float:
        """Seconds since the current mode was entered (nan before the first update)."""
        return t - self._t_mode

    def holding(self, t: float) -> bool:
        """Degraded for more than ``hold_after_degraded`` at ``t`` [s]: the leaders pause,
        the follower holds still."""
        h = self.hold_after_degraded
        return (h is not None and self._mode is Mode.DEGRADED
                and self.time_in_mode(t) > h)

    def update(self, t: float, inputs: ModeInputs) -> Transition | None:
        """One step at ``t`` [s]; the transition it made, if any."""
        if self._mode in (Mode.ABORT, Mode.HOLD):  # terminal; commanded (left by resume)
            return None
        self._track_errors(t, inputs)
        nxt = self._next(t, inputs)
        return None if nxt is None else self._enter(t, *nxt)

    def abort(self, t: float, reason: str) -> Transition | None:
        """External abort at ``t`` [s]; None when already aborted."""
        if self._mode is Mode.ABORT:
            return None
        return self._enter(t, Mode.ABORT, reason)

    def hold(self, t: float, reason: str) -> Transition | None:
        """Commanded hold at ``t`` [s]; None when already holding or aborted."""
        if self._mode in (Mode.ABORT, Mode.HOLD):
            return None
        return self._enter(t, Mode.HOLD, reason)

    def resume(self, t: float, reason: str) -> Transition | None:
        """Leave a commanded hold at ``t`` [s]: ``recovering`` (range ages counted from
        now, as after ``lost``), or ``waiting`` if no range was used before; None when not
        holding."""
        if self._mode is not Mode.HOLD:
            return None
        return self._enter(t, Mode.RECOVERING if self._ranged else Mode.WAITING, reason)

    def start(self) -> bool:
        """Let ``waiting`` end at the next range; False when already started."""
        if self.started:
            return False
        self.started = True
        return True

    # -- transitions ----------------------------------------------------------------------
    def _enter(self, t: float, new: Mode, reason: str) -> Transition:
        old = self._mode
        if old in (Mode.WAITING, Mode.LOST, Mode.HOLD) or self.holding(t):
            self._t_epoch = t
        if old is Mode.WAITING and new is not Mode.HOLD:
            self._ranged = True
        if new in (Mode.LOST, Mode.HOLD):
            self._t_small = None
        self._mode, self._t_mode = new, t
        return Transition(t, old, new, reason)

    def _next(self, t: float, x: ModeInputs) -> tuple[Mode, str] | None:
        mode = self._mode
        if mode is Mode.WAITING:
            return self._from_waiting(x)
        if mode is Mode.LOST:
            return self._from_lost(t, x)
        lost = self._lost_reason(t, x)
        if lost is not None:
            return Mode.LOST, lost
        stale = self._stale_reason(t, x)
        if mode is Mode.DEGRADED:
            return None if stale is not None else self._from_degraded(t, x)
        if stale is not None:
            return Mode.DEGRADED, stale
        if mode is Mode.IN_FORMATION:
            return self._leave_formation(x)
        return self._settled(t, x)

    def _from_waiting(self, x: ModeInputs) -> tuple[Mode, str] | None:
        if not self.started:
            return None
        heard = [str(i) for i, a in x.range_age.items() if a is not None]
        if not heard:
            return None
        return Mode.ACQUIRING, f"first range from leader {' and '.join(heard)}"

    def _from_lost(self, t: float, x: ModeInputs) -> tuple[Mode, str] | None:
        cfg = self.cfg
        if t - self._t_mode > cfg.abort_after_lost:
            return Mode.ABORT, f"lost for {t - self._t_mode:.1f} s"
        if self._lost_reason(t, x) is not None:
            return None
        leader, age = min(((i, a) for i, a in x.range_age.items() if a is not None),
                          key=lambda ia: ia[1])
        reason = f"range from leader {leader} again ({age:.1f} s old)"
        if x.sigma is not None:
            reason += f", position sigma {x.sigma:.1f} m"
        return Mode.RECOVERING, reason

    def _from_degraded(self, t: float, x: ModeInputs) -> tuple[Mode, str]:
        heard = " and ".join(str(i) for i in self._stale)
        if self._held(t, x):
            return Mode.IN_FORMATION, f"leader {heard} heard again, {self._within()}"
        return Mode.RECOVERING, f"leader {heard} heard again, not yet in formation"

    def _settled(self, t: float, x: ModeInputs) -> tuple[Mode, str] | None:
        return (Mode.IN_FORMATION, self._within()) if self._held(t, x) else None

    def _leave_formation(self, x: ModeInputs) -> tuple[Mode, str] | None:
        tol = self.cfg.leave_formation_tol
        if abs(x.eps_hat) <= tol and abs(x.delta_hat) <= tol:
            return None
        return (Mode.ACQUIRING, f"|eps_hat| {abs(x.eps_hat):.1f} m, |delta_hat| "
                f"{abs(x.delta_hat):.1f} m: above {tol:.1f} m")

    # -- conditions -----------------------------------------------------------------------
    def _ages(self, t: float, x: ModeInputs) -> dict[int, float]:
        """Range age [s] per leader, counted at most from the start of ranging or of
        recovering."""
        since = t - self._t_epoch
        return {i: since if a is None else min(a, since) for i, a in x.range_age.items()}

    def _lost_reason(self, t: float, x: ModeInputs) -> str | None:
        cfg = self.cfg
        ages = self._ages(t, x)
        newest = min(ages.values(), default=math.inf)
        if newest > cfg.lost_after:
            return f"no range from either leader for {newest:.1f} s"
        if x.sigma is not None and x.sigma > cfg.lost_sigma:
            return f"position sigma {x.sigma:.1f} m above {cfg.lost_sigma:.1f} m"
        return None

    def _stale_reason(self, t: float, x: ModeInputs) -> str | None:
        """Why a leader is stale (None if none is); remembers which are."""
        ages = self._ages(t, x)
        stale = [i for i, a in ages.items() if a > self.cfg.degraded_after]
        self._stale = tuple(stale) if stale else self._stale
        if not stale:
            return None
        return "; ".join(self._silent(i, ages[i], x.range_age[i]) for i in stale)

    @staticmethod
    def _silent(leader: int, age: float, real: float | None) -> str:
        reason = f"no range from leader {leader} for {age:.1f} s"
        if real is None:
            return reason + " (none yet)"
        return reason + (f" (last one {real:.1f} s ago)" if real > age + 0.05 else "")

    def _track_errors(self, t: float, x: ModeInputs) -> None:
        """Restart the hold timer when an error is above in_formation_tol or unknown, or
        the estimate is not consistent (the robust start has not handed over)."""
        tol = self.cfg.in_formation_tol
        small = abs(x.eps_hat) <= tol and abs(x.delta_hat) <= tol  # False for nan
        small = small and x.consistent  # an unchecked estimate's errors say nothing
        if not small or self._mode in (Mode.WAITING, Mode.LOST, Mode.HOLD):
            self._t_small = None
        elif self._t_small is None:
            self._t_small = t

    def _held(self, t: float, x: ModeInputs) -> bool:
        """The errors within in_formation_tol for in_formation_hold, and every leader heard
        since the start of ranging or of recovering."""
        since = t - self._t_epoch
        heard = all(a is not None and a <= since for a in x.range_age.values())
        return (heard and self._t_small is not None
                and t - self._t_small >= self.cfg.in_formation_hold)

    def _within(self) -> str:
        cfg = self.cfg
        return (f"|eps_hat|, |delta_hat| within {cfg.in_formation_tol:.1f} m for "
                f"{cfg.in_formation_hold:.1f} s")
