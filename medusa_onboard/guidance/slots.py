"""A follower's slot in the formation, its formation errors, and the slots' bounds.

Frame (the *formation frame*, as in :mod:`medusa_onboard.estimation.joint`): origin at
the leaders' midpoint, x along the formation heading, y to starboard, metres. Leader 2
(port) is at ``(0, -d/2)``, leader 3 (starboard) at ``(0, +d/2)``; ``d`` [m] is the
leaders' baseline, the formation side. A slot is where a follower should be, given either

* as the desired horizontal ranges ``(r2, r3)`` [m] to leaders 2 and 3 (the position is
  then the solution *behind* the baseline, x < 0), or
* as an offset ``(behind, lateral)`` [m]: ``x = -behind``, ``y = lateral`` (+ starboard).

The paper's triangle is the slot ``r2 = r3 = d`` (offset ``(sqrt(3)/2 d, 0)``).

Formation errors of a follower whose ranges are ``z2``, ``z3`` (the paper's section II,
:func:`medusa_onboard.control.formation.formation_errors`, generalised to a slot):
common mode ``eps = (z2 + z3)/2 - (r2 + r3)/2`` and differential mode
``delta = (z3 - z2) - (r3 - r2)``. For the paper slot they are bit for bit the paper's
``eps = (z2 + z3)/2 - d`` and ``delta = z3 - z2`` (``0.5 * (d + d) == d`` and
``d - d == 0`` exactly in floating point).

Bounds (:func:`slot_problems`), every one a parameter of :class:`SlotBounds`:

* **behind the leaders**: ``x < 0``; in front, the two ranges have the mirror solution
  behind and the law cannot tell them apart (docs/decisions.md, the robust start).
* **away from the baseline**: the minimum angle between the two lines of sight to the
  leaders, ``theta``, must lie in ``[theta_min, 180 deg - theta_min]``. Why an angle: a
  range's gradient is the unit line of sight, so the two gradients become parallel on the
  baseline's line (``theta`` = 180 deg between the leaders, 0 outside them) and the
  direction normal to both is unobservable to first order. With unit gradients at angle
  ``theta``, ``H'H`` has eigenvalues ``1 +- cos theta`` and the 2-D position GDOP is
  ``sqrt(2) / |sin theta|``: one number, the same at ``theta`` and ``180 - theta``, which is
  why the bound is symmetric. The paper slot has ``theta`` = 60 deg (GDOP 1.63) at any d;
  the default ``theta_min`` = 30 deg allows GDOP 2.83, 1.73 times the paper slot's
  position error for the same range noise. At d = 13 m it keeps a slot on the centre line
  between 1.74 m (``theta`` = 150 deg) and 24.3 m (30 deg) behind the midpoint. Far behind,
  the lines of sight close up too (the lateral position is then poorly observed), so the
  same angle bounds the slot's distance.
* **away from the leaders**: at least ``min_separation`` [m] from each leader.
* **apart from each other**: two followers each within ``estimator_error`` [m] of their
  slot may be ``2 estimator_error`` closer than their slots; the slots must be at least
  ``2 estimator_error + safety_distance`` apart (to ``SPACING_TOLERANCE``: a slot given as an
  offset comes back from its ranges a few 1e-15 m off, and offsets exactly the bound apart
  are accepted).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pydantic import Field, model_validator

from medusa_onboard.common.config import Model

PAPER_SIGHT_ANGLE_DEG = 60.0  # the equilateral triangle's angle at the follower
SPACING_TOLERANCE = 1e-9  # [m] the round trip offset -> ranges -> position (module doc)


@dataclass(frozen=True)
class Slot:
    """A slot by its desired horizontal ranges [m] to leader 2 (port) and leader 3; build
    it with :func:`slot_from_ranges` or :func:`slot_from_offset` (they validate it)."""

    name: str
    r2: float
    r3: float
    d: float  # the leaders' baseline this slot is for [m]

    @property
    def position(self) -> tuple[float, float]:
        """``(x, y)`` [m] in the formation frame (the solution behind the baseline)."""
        return position_from_ranges(self.r2, self.r3, self.d)


def paper_slot(d: float, name: str = "paper") -> Slot:
    """The paper's triangle: both ranges ``d``."""
    return slot_from_ranges(name, d, d, d)


def slot_from_ranges(name: str, r2: float, r3: float, d: float) -> Slot:
    """A slot from its desired ranges [m]; ValueError naming the slot when no point has
    them (triangle inequality: ``|r2 - r3| < d < r2 + r3``)."""
    if d <= 0:
        raise ValueError(f"slot {name!r}: the baseline d = {d} must be positive")
    if not (abs(r2 - r3) < d < r2 + r3):
        raise ValueError(
            f"slot {name!r}: ranges r2 = {r2}, r3 = {r3} do not close a triangle with "
            f"d = {d} (need |r2 - r3| < d < r2 + r3)"
        )
    return Slot(name=name, r2=r2, r3=r3, d=d)


def slot_from_offset(name: str, behind: float, lateral: float, d: float) -> Slot:
    """A slot ``behind`` [m] the midpoint and ``lateral`` [m] to starboard of it."""
    if behind <= 0:
        raise ValueError(f"slot {name!r}: behind = {behind} must be > 0 (x < 0)")
    r2, r3 = ranges_at(-behind, lateral, d)
    return slot_from_ranges(name, r2, r3, d)


def ranges_at(x: float, y: float, d: float) -> tuple[float, float]:
    """Horizontal ranges [m] from ``(x, y)`` [m, formation frame] to leaders 2 and 3."""
    return math.hypot(x, y + 0.5 * d), math.hypot(x, y - 0.5 * d)


def position_from_ranges(r2: float, r3: float, d: float) -> tuple[float, float]:
    """``(x, y)`` [m] with ranges ``r2``, ``r3`` to leaders 2 and 3, x <= 0."""
    y = (r2 * r2 - r3 * r3) / (2.0 * d)
    x = -math.sqrt(max(0.0, r2 * r2 - (y + 0.5 * d) ** 2))
    return x, y


def offset_of(slot: Slot) -> tuple[float, float]:
    """``(behind, lateral)`` [m] of a slot."""
    x, y = slot.position
    return -x, y


@dataclass(frozen=True)
class SlotErrors:
    eps: float  # common mode [m]
    delta: float  # differential mode [m]


def slot_errors(z2: float, z3: float, slot: Slot) -> SlotErrors:
    """Formation errors from ranges ``z2``, ``z3`` [m] against ``slot`` (module doc)."""
    return SlotErrors(
        eps=0.5 * (z2 + z3) - 0.5 * (slot.r2 + slot.r3), delta=(z3 - z2) - (slot.r3 - slot.r2)
    )


def errors_at(x: float, y: float, slot: Slot) -> SlotErrors:
    """Formation errors of a follower at ``(x, y)`` [m, formation frame]."""
    z2, z3 = ranges_at(x, y, slot.d)
    return slot_errors(z2, z3, slot)


def sight_angle_deg(x: float, y: float, d: float) -> float:
    """Angle [deg] at ``(x, y)`` between the lines of sight to the two leaders."""
    ux, uy, vx, vy = -x, -0.5 * d - y, -x, 0.5 * d - y
    return math.degrees(abs(math.atan2(ux * vy - uy * vx, ux * vx + uy * vy)))


def gdop(x: float, y: float, d: float) -> float:
    """2-D position GDOP of the two ranges at ``(x, y)``: ``sqrt(2)/|sin theta|``."""
    s = abs(math.sin(math.radians(sight_angle_deg(x, y, d))))
    return math.inf if s == 0.0 else math.sqrt(2.0) / s


class SlotSpec(Model):
    """A slot as a mission gives it: ``ranges = [r2, r3]`` or ``offset = [behind,
    lateral]`` [m], exactly one."""

    name: str = Field(min_length=1, description="the follower's slot name")
    ranges: tuple[float, float] | None = Field(None, description="desired ranges to "
                                               "leaders 2 and 3 [m]")
    offset: tuple[float, float] | None = Field(None, description="behind the leaders' "
                                               "midpoint and to starboard [m]")

    @model_validator(mode="after")
    def _one(self) -> SlotSpec:
        if (self.ranges is None) == (self.offset is None):
            raise ValueError(f"slot {self.name!r}: give exactly one of ranges, offset")
        return self

    def to_slot(self, d: float) -> Slot:
        if self.ranges is not None:
            return slot_from_ranges(self.name, *self.ranges, d)
        return slot_from_offset(self.name, *self.offset, d)


class SlotBounds(Model):
    min_sight_angle_deg: float = Field(
        30.0, gt=0, lt=90, description="lines of sight to the leaders at least this far apart "
        "and from 180 deg [deg]"
    )
    min_separation: float = Field(4.0, gt=0, description="distance kept from a leader [m]")
    estimator_error: float = Field(1.5, ge=0, description="worst position error of a "
                                   "follower's estimate [m]")
    safety_distance: float = Field(4.0, ge=0, description="kept between two followers on "
                                   "top of their estimators' errors [m]")


def slot_problems(slots: Sequence[Slot], bounds: SlotBounds) -> list[str]:
    """Every reason the slots are refused, one string each, naming the slot and the bound
    (empty: accepted)."""
    out: list[str] = []
    for s in slots:
        x, y = s.position
        if x >= 0:
            out.append(f"slot {s.name!r}: x = {x:.2f} m is not behind the leaders (x < 0)")
            continue
        theta = sight_angle_deg(x, y, s.d)
        lo = bounds.min_sight_angle_deg
        if not (lo <= theta <= 180.0 - lo):
            out.append(
                f"slot {s.name!r}: the leaders are seen {theta:.1f} deg apart, outside "
                f"[{lo:g}, {180 - lo:g}] deg (GDOP {gdop(x, y, s.d):.2f}; too close to the "
                "leaders' baseline line, where the range-only geometry degenerates)"
            )
        for leader, ly in ((2, -0.5 * s.d), (3, 0.5 * s.d)):
            dist = math.hypot(x, y - ly)
            if dist < bounds.min_separation:
                out.append(
                    f"slot {s.name!r}: {dist:.2f} m from leader {leader}, under "
                    f"min_separation = {bounds.min_separation:g} m"
                )
    need = 2.0 * bounds.estimator_error + bounds.safety_distance
    for i, a in enumerate(slots):
        for b in slots[i + 1:]:
            (xa, ya), (xb, yb) = a.position, b.position
            dist = math.hypot(xa - xb, ya - yb)
            if dist < need - SPACING_TOLERANCE:
                out.append(
                    f"slots {a.name!r} and {b.name!r}: {dist:.2f} m apart, under 2 x "
                    f"estimator_error + safety_distance = {need:g} m"
                )
    return out


def check_slots(slots: Sequence[Slot], bounds: SlotBounds) -> None:
    """ValueError with every problem of :func:`slot_problems`, one per line."""
    problems = slot_problems(slots, bounds)
    if problems:
        raise ValueError("\n".join(problems))
