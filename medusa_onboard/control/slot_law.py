"""The formation law on an offset slot (issue 19; docs/fleet-accuracy.md).

Frame: the formation frame of :mod:`medusa_onboard.guidance.slots` (origin at the leaders'
midpoint, x along the formation heading, y to starboard, metres; leader 2 at ``(0, -d/2)``,
leader 3 at ``(0, +d/2)``). A slot is ``behind`` [m] the midpoint (``x = -behind``) and
``lateral`` [m] to starboard of it.

**Decoupled errors.** The paper's errors ``eps = (z2 + z3)/2 - d`` and ``delta = z3 - z2``
are, to first order, ``(eps, delta) = J (db, dy)`` for a follower ``db`` [m] farther behind
and ``dy`` [m] farther to starboard than its slot, with ``J`` the Jacobian of
``(eps, delta)`` w.r.t. ``(behind, lateral)`` at the slot. On the paper's apex
``J = P = diag(sqrt(3)/2, -1)``: the speed law sees only along-track errors, the heading
law only lateral ones. On an offset slot ``J`` is full (front-port of fleet_k4.toml,
9 m behind and 4.5 m to port: ``J = [[0.81, -0.28], [-0.34, -0.99]]``): a lateral error
drives the speed and an along-track error the heading, and the diagonal terms differ from
the paper's, so the paper's gains act as other gains. The law on a slot uses
``(eps_c, delta_c) = M (eps, delta)`` with ``M = P J^-1``: the position error in the
formation frame (``J^-1``) weighted as the paper's apex weights it (``P``), so the paper's
gains have on any slot the effect they have on the apex. At the apex ``M = I``.

**Turn feed-forward of an offset point.** A point of a rigid formation turning at
``omega`` [rad/s, + to starboard] with its midpoint at speed ``v`` moves with
``(v - omega lateral, -omega behind)`` in the formation frame: the heading offset
``atan2(omega behind, v - omega lateral)`` (the paper apex's ``atan2(omega L, v)`` for
``lateral`` = 0) and the speed ``hypot(v - omega lateral, omega behind)``: a slot on the
outside of a turn must go faster than the midpoint, one on the inside slower. The law adds
that speed, less ``v``, to its speed reference; ``xi`` stays the midpoint's speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

SQRT3_2 = math.sqrt(3.0) / 2.0
Matrix2 = tuple[float, float, float, float]  # row-major (a, b, c, e): [[a, b], [c, e]]


def error_jacobian(behind: float, lateral: float, d: float) -> Matrix2:
    """``d(eps, delta) / d(behind, lateral)`` at a point ``behind`` [m] the leaders'
    midpoint and ``lateral`` [m] to starboard, leaders' baseline ``d`` [m] (unitless)."""
    x, y = -behind, lateral
    z2, z3 = math.hypot(x, y + 0.5 * d), math.hypot(x, y - 0.5 * d)
    # d/d(behind) = -d/dx; a range's gradient is its unit line of sight from the leader
    return (
        -0.5 * (x / z2 + x / z3),
        0.5 * ((y + 0.5 * d) / z2 + (y - 0.5 * d) / z3),
        x / z2 - x / z3,
        (y - 0.5 * d) / z3 - (y + 0.5 * d) / z2,
    )


def decoupling(behind: float, lateral: float, d: float) -> Matrix2:
    """``M = P J^-1`` (module doc) at the slot; ValueError where ``J`` is singular (on the
    line of the leaders' baseline, which the slots' bounds keep every slot away from)."""
    a, b, c, e = error_jacobian(behind, lateral, d)
    det = a * e - b * c
    if abs(det) < 1e-9:
        raise ValueError(f"slot ({behind}, {lateral}) m: eps and delta do not observe the "
                         "position there (on the leaders' baseline line)")
    return (SQRT3_2 * e / det, -SQRT3_2 * b / det, c / det, -a / det)


@dataclass(frozen=True)
class SlotTarget:
    """A follower's slot for the law: desired ranges ``r2``, ``r3`` [m] to the port and
    starboard leaders, ``behind`` [m] the leaders' midpoint and ``lateral`` [m] to
    starboard of it, and the decoupling ``M`` (None: the raw errors). Build it with
    :func:`slot_target`."""

    r2: float
    r3: float
    behind: float
    lateral: float = 0.0
    decouple: Matrix2 | None = None


def slot_target(r2: float, r3: float, behind: float, lateral: float, d: float) -> SlotTarget:
    """The slot with its decoupling at baseline ``d`` [m]."""
    return SlotTarget(r2, r3, behind, lateral, decoupling(behind, lateral, d))


def decoupled(slot: SlotTarget, eps: float, delta: float) -> tuple[float, float]:
    """``(eps_c, delta_c) = M (eps, delta)`` [m] (``(eps, delta)`` without ``M``)."""
    if slot.decouple is None:
        return eps, delta
    a, b, c, e = slot.decouple
    return a * eps + b * delta, c * eps + e * delta


def goal_motion(slot: SlotTarget, v: float, omega: float) -> tuple[float, float]:
    """Heading offset [rad, + to starboard] and speed [m/s] of the slot's point of a
    formation whose midpoint moves at ``v`` [m/s] turning at ``omega`` [rad/s]."""
    along, across = v - omega * slot.lateral, -omega * slot.behind
    return math.atan2(across, along), math.hypot(along, across)
