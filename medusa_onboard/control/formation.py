"""Range-only formation control law (paper section II; NGCUV 2012).

Errors from the two ranges ``z2``, ``z3`` [m] to the leaders and the formation side ``d``:
common mode ``eps = (z2 + z3)/2 - d`` and differential mode ``delta = z3 - z2``.

- Speed law (II-B): ``v = Ksp*eps + xi``, ``xi' = Ki*eps``; ``xi`` is the integral state and
  the follower's estimate of the formation speed. Local stability needs
  ``Ki < sqrt(3)/8 * Ksp``, checked when the gains are built.
- Heading law (II-C): ``psi = psi_f_hat + gamma(Khp*delta)``, ``gamma(y) = (pi/2) sat(y)``.
- Optional turn feed-forward (not in the paper, ``turn_feedforward``): on a turn of rate
  ``omega`` the goal point, ``L = sqrt(3)/2 d`` behind the leaders, moves like a point of a
  rigid body and its velocity points ``atan(omega L / v_f)`` to the outside of the turn
  (a car's rear swings out). Without it the heading law can only supply that angle from a
  standing ``delta`` error of about ``atan(omega L / v_f) / (pi/2 Khp)``. With it,
  ``psi = psi_f_hat - atan2(omega_hat L, xi) + gamma(Khp*delta)``.

A slot (issue 19, :mod:`medusa_onboard.guidance.slots`): desired ranges ``(r2, r3)``
instead of ``(d, d)``, :class:`SlotTarget`; then ``eps = (z2 + z3)/2 - (r2 + r3)/2``,
``delta = (z3 - z2) - (r3 - r2)``; the law acts on the decoupled errors ``M (eps, delta)``
(``M`` from :func:`medusa_onboard.control.slot_law.slot_target`; none: the raw errors) and
its turn feed-forward is the slot point's rigid-body motion, heading and speed
(:mod:`medusa_onboard.control.slot_law`, docs/fleet-accuracy.md). ``slot`` None is the
paper's triangle, bit for bit.

Geometry (frame check, tested): leader 2 is seen at ``psi_f - 30 deg`` and leader 3 at
``psi_f + 30 deg`` at the goal; with NED headings (clockwise) leader 2 is the *port* leader.
``delta > 0`` means leader 3 (starboard) is farther, so the law turns to starboard.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pydantic import Field, model_validator

from medusa_onboard.common.angles import sat, wrap_pi
from medusa_onboard.common.config import Model
from medusa_onboard.control.slot_law import SlotTarget, decoupled, goal_motion

__all__ = ["FormationController", "FormationErrors", "FormationGains", "SlotTarget",
           "formation_errors", "heading_offset"]

SQRT3_2 = math.sqrt(3.0) / 2.0


class FormationGains(Model):
    ksp: float = Field(0.12, gt=0, description="speed proportional gain [1/s]")
    ki: float = Field(0.004, gt=0, description="speed integral gain [1/s^2]")
    khp: float = Field(0.25, gt=0, description="heading gain [1/m], inside the saturation")
    v_min: float = Field(0.0, ge=0, description="lowest speed reference [m/s]")
    v_max: float = Field(1.0, gt=0, description="highest speed reference [m/s]")
    xi_initial: float = Field(0.0, ge=0, description="initial formation-speed estimate [m/s]")
    turn_feedforward: bool = Field(False, description="add the rigid-formation turn angle")
    turn_ff_max_deg: float = Field(
        30.0, gt=0, le=90, description="limit of the feed-forward angle [deg]"
    )

    @model_validator(mode="after")
    def _stable(self) -> FormationGains:
        bound = math.sqrt(3.0) / 8.0 * self.ksp
        if self.ki >= bound:
            raise ValueError(
                f"ki = {self.ki} must be below sqrt(3)/8 * ksp = {bound:.4f} for local stability"
            )
        if self.v_min >= self.v_max:
            raise ValueError("v_min must be below v_max")
        return self


@dataclass(frozen=True)
class FormationErrors:
    eps: float  # common mode [m]
    delta: float  # differential mode [m]


def formation_errors(z2: float, z3: float, d: float,
                     slot: SlotTarget | None = None) -> FormationErrors:
    """eps, delta [m] of ranges ``z2``, ``z3`` [m]: against ``(d, d)`` (``slot`` None, the
    paper's) or the slot's ranges (``guidance.slots.slot_errors``)."""
    if slot is None:
        return FormationErrors(eps=0.5 * (z2 + z3) - d, delta=z3 - z2)
    return FormationErrors(eps=0.5 * (z2 + z3) - 0.5 * (slot.r2 + slot.r3),
                           delta=(z3 - z2) - (slot.r3 - slot.r2))


def heading_offset(khp: float, delta: float) -> float:
    """``gamma(Khp*delta) = (pi/2) sat(Khp*delta)`` [rad]."""
    return 0.5 * math.pi * sat(khp * delta)


class FormationController:
    """PI speed law with anti-windup and limits, saturated heading law."""

    def __init__(self, gains: FormationGains, d: float, slot: SlotTarget | None = None
                 ) -> None:
        if d <= 0:
            raise ValueError("formation side d must be positive")
        self.g = gains
        self.d = d
        self.slot = slot
        self.xi = gains.xi_initial
        self.eps = math.nan
        self.delta = math.nan
        self.v_ref = 0.0
        self.psi_ref = math.nan
        self._t: float | None = None

    def step(
        self, t: float, z2: float, z3: float, psi_f_hat: float, psi_f_rate: float = 0.0
    ) -> tuple[float, float]:
        """Speed [m/s] and heading [rad] references from range estimates [m], the formation
        heading estimate [rad] and (for the turn feed-forward) its rate [rad/s]."""
        g = self.g
        e = formation_errors(z2, z3, self.d, self.slot)
        dt = 0.0 if self._t is None else max(0.0, t - self._t)
        self._t = t
        if self.slot is None:  # the paper's law, its operations in their order of before
            eps, delta = e.eps, e.delta
            v_unsat = g.ksp * eps + self.xi
        else:
            eps, delta = decoupled(self.slot, e.eps, e.delta)
            v_unsat = g.ksp * eps + self._slot_ff(psi_f_rate)[1]
        v = min(g.v_max, max(g.v_min, v_unsat))
        # conditional integration: do not wind further into a saturated speed
        winding_up = (v_unsat > g.v_max and eps > 0) or (v_unsat < g.v_min and eps < 0)
        if not winding_up:
            self.xi = min(g.v_max, max(g.v_min, self.xi + g.ki * eps * dt))
        self.eps, self.delta = e.eps, e.delta
        self.v_ref = v
        # the feed-forward with the updated xi (the paper's order of before)
        turn = self._ff(psi_f_rate) if self.slot is None else -self._slot_ff(psi_f_rate)[0]
        self.psi_ref = wrap_pi(psi_f_hat + heading_offset(g.khp, delta) - turn)
        return self.v_ref, self.psi_ref

    def coast(self, t: float, psi_f_hat: float, psi_f_rate: float = 0.0) -> tuple[float, float]:
        """Move with the formation as last estimated (speed xi, heading psi_f_hat): used
        while the ranges are too old to act on. The integrator is frozen."""
        self._t = t
        if self.slot is None:
            self.v_ref = min(self.g.v_max, max(self.g.v_min, self.xi))
            self.psi_ref = wrap_pi(psi_f_hat - self._ff(psi_f_rate))
        else:
            ff, v_goal = self._slot_ff(psi_f_rate)
            self.v_ref = min(self.g.v_max, max(self.g.v_min, v_goal))
            self.psi_ref = wrap_pi(psi_f_hat + ff)
        return self.v_ref, self.psi_ref

    def _ff(self, psi_f_rate: float) -> float:
        g = self.g
        if not g.turn_feedforward or self.xi <= 0.05:
            return 0.0
        # the paper's apex, the products in their order of before
        ff = math.atan2(psi_f_rate * SQRT3_2 * self.d, self.xi)
        return sat(ff, math.radians(g.turn_ff_max_deg))

    def _slot_ff(self, psi_f_rate: float) -> tuple[float, float]:
        """A slot's turn feed-forward: heading offset [rad, + to starboard] and speed
        [m/s] of its point (``slot_law.goal_motion``); ``(0, xi)`` without it."""
        g = self.g
        assert self.slot is not None
        if not g.turn_feedforward or self.xi <= 0.05:
            return 0.0, self.xi
        ff, v_goal = goal_motion(self.slot, self.xi, psi_f_rate)
        return sat(ff, math.radians(g.turn_ff_max_deg)), v_goal
