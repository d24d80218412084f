"""Faults a mission injects, the same ``[[faults]]`` table for ``simulate`` and ``run``.

    [[faults]]
    kind = "modem_silent"   # see KINDS
    target = 2              # system id, where the kind has one (a vehicle of the mission's
                            # plan: target_problem; the depth kinds a follower, left out =
                            # the fleet's first; heading a leader)
    start = 300.0           # s of mission time
    end = 330.0             # s; left out = for good (a kill restarts at ``end``)

Kinds (what each does; the world applies the channel and sensor ones, identically in both
shells, so a scenario gives the same run in ``simulate`` and ``run``):

- ``loss_burst``: every frame on the acoustic channel is lost (no target).
- ``modem_silent``: the target's modem neither sends nor hears (its frames and every frame
  to it are lost).
- ``link_loss``: a bad link to the target: each frame it sends, and each frame to it, is
  lost with the probability that loses ``exchange_loss`` (default 0.44) of its two-way
  exchanges, ``1 - sqrt(1 - exchange_loss)`` per frame, on top of the channel's own losses;
  with ``burst_s`` > 0 the link is bursty instead: the fault's time is cut in windows of
  ``burst_s`` s from its start, each one lost whole (every frame from or to the target)
  with probability ``exchange_loss``, drawn from the window's index and the target alone
  (the same windows in both shells and for every seed).
- ``outlier_storm``: each two-way range is a multipath outlier with ``outlier_prob``
  (default 0.5) instead of the channel's own probability (no target).
- ``heading_corrupt``: the heading byte of every range reply the target leader sends is off
  by ``heading_offset_deg`` (default 90 deg): a leader whose compass or software is wrong.
- ``clock_jump``: the target's clock steps ``clock_offset`` s (default 30 s; negative = back,
  finite and not 0) at ``start`` and stays there (a vehicle computer whose clock is
  resynced; no ``end``: a second step would be another fault). Its sensor time stamps,
  acoustic times and radio time stamps all carry the offset. One difference between the
  shells: a transmission the vehicle had already scheduled before the jump goes at its
  world time in ``simulate``, at once in ``run`` (the daemon's modem holds it on the
  vehicle's clock, on which its time has passed), as a real modem would.
- ``depth_stuck``: the target follower's pressure-depth reading freezes at the value it
  had when the fault began.
- ``depth_offset``: ``value`` [m] is added to the target follower's depth readings.
- ``depth_lost``: the target follower has no depth reading (``NavSample.depth`` None).
- ``vertical_thruster``: the target follower's vertical thrust is scaled by ``value``
  (efficiency 0..1; 0 = dead): a thruster that cannot hold depth.

  These four (:data:`FOLLOWER_TARGET`) hit a follower only; ``target`` left out = the
  fleet's first follower (what they hit before a fleet existed: a one-follower mission
  reads the same). Each follower's depth sensor and heave see only their own
  (:meth:`Faults.of_follower`).
- ``kill`` (``run`` only): SIGKILL of the target's daemon at ``start``; restarted at
  ``end`` when given (the same command; its logs are appended, its core starts afresh, so
  a follower re-acquires the formation from ranges alone). Meanwhile the world steps the
  vehicle with zero thrust (a rebooting computer) and what the channel delivers to it is
  lost; at the restart, simulated time stands still until the new daemon answers (at most
  ``[sitl] startup_timeout``). A daemon that dies unplanned ends the run, or, with
  ``[sitl] restart_on_death``, is restarted like a kill with ``end`` = its death +
  ``restart_delay``.
- ``stall`` (``run`` only): SIGSTOP of the target's daemon at ``start``, SIGCONT after
  ``end - start`` seconds of *wall* time: in lockstep simulated time stands still while a
  vehicle does not answer, so a stall is measured in wall time. A stall longer than the
  world's ``[sitl] answer_timeout`` ends the run, naming the stalled vehicle. ``end`` is
  required in practice: a stall without one lasts for good (the run ends at the timeout).
- ``world_freeze`` (``run`` only): the world process stops stepping and answering at
  ``start`` for ``end - start`` wall seconds (for good without ``end``); the orchestrator's
  watchdog (``[sitl] watchdog_timeout``) names it and stops the run; a freeze shorter than
  the watchdog only delays the run.

:data:`RUN_ONLY` kinds make ``simulate`` exit 2 (there are no processes to kill there).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from medusa_onboard.common.config import Model

Kind = Literal["modem_silent", "link_loss", "loss_burst", "outlier_storm", "heading_corrupt",
               "clock_jump", "depth_stuck", "depth_offset", "depth_lost", "vertical_thruster",
               "kill", "stall", "world_freeze"]
KINDS: tuple[str, ...] = Kind.__args__  # type: ignore[attr-defined]
RUN_ONLY = frozenset({"kill", "stall", "world_freeze"})
NO_TARGET = frozenset({"loss_burst", "outlier_storm", "world_freeze"})
LEADER_TARGET = frozenset({"heading_corrupt"})
FOLLOWER_TARGET = frozenset({"depth_stuck", "depth_offset", "depth_lost", "vertical_thruster"})
VALUE_KINDS = frozenset({"depth_offset", "vertical_thruster"})


class Fault(Model):
    """One ``[[faults]]`` entry (see the module docstring)."""

    kind: Kind
    target: int | None = Field(None, ge=1, le=255, description="system id of the vehicle it "
                               "hits (one of the mission's: target_problem)")
    start: float = Field(ge=0, description="mission time it begins [s]")
    end: float | None = Field(None, description="when it ends [s]; none = for good")
    outlier_prob: float = Field(
        0.5, ge=0, le=1, description="outlier_storm: outlier probability per two-way range")
    heading_offset_deg: float = Field(
        90.0, ge=-180, le=180, description="heading_corrupt: error of the heading byte [deg]")
    clock_offset: float = Field(
        30.0, allow_inf_nan=False,
        description="clock_jump: how far the target's clock steps [s], + ahead, - back; not 0")
    exchange_loss: float = Field(
        0.44, gt=0, le=1, description="link_loss: share of the target's two-way exchanges "
        "lost (each frame from or to it lost with 1 - sqrt(1 - exchange_loss))")
    value: float | None = Field(
        None, allow_inf_nan=False, description="depth_offset: added depth [m]; "
        "vertical_thruster: efficiency of the vertical thrust, 0..1")
    burst_s: float = Field(
        0.0, ge=0, allow_inf_nan=False, description="link_loss: 0 = frames lost each on "
        "its own; > 0 = windows of this length [s] lost whole with exchange_loss")

    def window_lost(self, t: float) -> bool:
        """``link_loss`` with ``burst_s``: the window holding ``t`` [s] is lost."""
        k = int((t - self.start) // self.burst_s)
        u = np.random.default_rng([k, self.target or 0, 16]).random()
        return bool(u < self.exchange_loss)

    @model_validator(mode="after")
    def _consistent(self) -> Fault:
        if self.end is not None and self.end <= self.start:
            raise ValueError(f"end ({self.end}) must be after start ({self.start})")
        if self.kind in NO_TARGET:
            if self.target is not None:
                raise ValueError(f"{self.kind} has no target (it hits the whole channel/world)")
        elif self.target is None and self.kind not in FOLLOWER_TARGET:
            raise ValueError(f"{self.kind} needs a target (a vehicle's system id)")
        if self.kind == "clock_jump" and self.end is not None:
            raise ValueError("clock_jump has no end: the clock steps and stays there")
        if self.kind == "clock_jump" and self.clock_offset == 0:
            raise ValueError("clock_jump: clock_offset must not be 0 (a step of 0 s is no fault)")
        if (self.value is None) == (self.kind in VALUE_KINDS):
            raise ValueError(f"value is required for {self.kind}" if self.value is None
                             else f"value is only for {', '.join(sorted(VALUE_KINDS))}")
        if self.kind == "vertical_thruster" and not 0.0 <= self.value <= 1.0:  # type: ignore[operator]
            raise ValueError(f"vertical_thruster: value (efficiency) must be in 0..1, "
                             f"got {self.value}")
        return self

    @property
    def stop(self) -> float:
        """``end``, or +inf for good [s]."""
        return math.inf if self.end is None else self.end

    def active(self, t: float) -> bool:
        """In force at mission time ``t`` [s] (``start <= t < end``)."""
        return self.start <= t < self.stop


def target_problem(fault: Fault, role_of: Callable[[int], str]) -> str | None:
    """Why ``fault``'s target does not fit the mission (``role_of``: the plan's
    ``Plan.role_of``, ValueError for an id it lacks), or None: a vehicle of the mission, a
    leader for :data:`LEADER_TARGET`, a follower for :data:`FOLLOWER_TARGET` (only they
    dive). Roles come from the plan, never from the id."""
    if fault.target is None:
        return None
    try:
        role = role_of(fault.target)
    except ValueError as e:
        return str(e)
    if fault.kind in LEADER_TARGET and role != "leader":
        return f"{fault.kind} targets a leader (ranging.leaders); {fault.target} is a {role}"
    if fault.kind in FOLLOWER_TARGET and role != "follower":
        return (f"{fault.kind} targets the followers (fleet.followers): only they dive; "
                f"{fault.target} is a {role}")
    return None


class Faults:
    """The channel- and sensor-level faults of a mission, asked by time (the world's view).

    Pure lookups; ``t`` is mission time [s].
    """

    def __init__(self, faults: Sequence[Fault]) -> None:
        self.faults = tuple(faults)
        self._by_kind: dict[str, tuple[Fault, ...]] = {
            k: tuple(f for f in self.faults if f.kind == k) for k in KINDS}

    def of(self, kind: str) -> tuple[Fault, ...]:
        return self._by_kind[kind]

    def of_follower(self, node: int, first: bool) -> Faults:
        """The :data:`FOLLOWER_TARGET` faults of follower ``node``: those that name it and,
        when it is the fleet's first (``first``), those that name no vehicle. What its
        depth sensor and its heave read (the methods below do not look at the target)."""
        return Faults([f for f in self.faults if f.kind in FOLLOWER_TARGET
                       and (f.target == node or (f.target is None and first))])

    def all_lost(self, t: float) -> bool:
        """A ``loss_burst`` in force."""
        return any(f.active(t) for f in self._by_kind["loss_burst"])

    def silent(self, t: float, node: int) -> bool:
        """``node``'s modem is silent (``modem_silent``)."""
        return any(f.target == node and f.active(t) for f in self._by_kind["modem_silent"])

    def link_loss(self, t: float, node: int) -> float:
        """Per-frame loss probability of ``link_loss`` faults on ``node``'s frames and the
        frames to it (the largest in force; 0 without one)."""
        ps = [(float(f.window_lost(t)) if f.burst_s > 0
               else 1.0 - math.sqrt(1.0 - f.exchange_loss))
              for f in self._by_kind["link_loss"] if f.target == node and f.active(t)]
        return max(ps, default=0.0)

    def outlier_prob(self, t: float) -> float | None:
        """The outlier probability of an ``outlier_storm`` in force (the largest), or None."""
        ps = [f.outlier_prob for f in self._by_kind["outlier_storm"] if f.active(t)]
        return max(ps) if ps else None

    def heading_offset(self, t: float, node: int) -> float:
        """Error [rad] added to ``node``'s reply heading byte (``heading_corrupt``)."""
        return sum(math.radians(f.heading_offset_deg) for f in self._by_kind["heading_corrupt"]
                   if f.target == node and f.active(t))

    def clock_offset(self, t: float, node: int) -> float:
        """How far [s] ``node``'s clock is ahead of mission time ``t`` (``clock_jump``;
        negative: behind)."""
        return sum(f.clock_offset for f in self._by_kind["clock_jump"]
                   if f.target == node and f.active(t))

    def depth_stuck(self, t: float) -> bool:
        """The follower's depth reading is frozen (``depth_stuck``; on :meth:`of_follower`)."""
        return any(f.active(t) for f in self._by_kind["depth_stuck"])

    def depth_lost(self, t: float) -> bool:
        """The follower has no depth reading (``depth_lost``; on :meth:`of_follower`)."""
        return any(f.active(t) for f in self._by_kind["depth_lost"])

    def depth_offset(self, t: float) -> float:
        """Error [m] added to the follower's depth readings (``depth_offset``; on
        :meth:`of_follower`)."""
        return sum(f.value for f in self._by_kind["depth_offset"]  # type: ignore[misc]
                   if f.active(t))

    def vertical_efficiency(self, t: float) -> float:
        """Efficiency 0..1 of the follower's vertical thrust (the lowest
        ``vertical_thruster`` in force; 1 without one; on :meth:`of_follower`)."""
        return min((f.value for f in self._by_kind["vertical_thruster"]  # type: ignore[misc]
                    if f.active(t)), default=1.0)

    def run_only(self) -> list[Fault]:
        """The faults only ``run`` can apply."""
        return [f for f in self.faults if f.kind in RUN_ONLY]
