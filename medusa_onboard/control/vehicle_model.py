"""Physical parameters of a MEDUSA-class vehicle (the DSOR "mred" simulator values).

One place for these numbers: the SITL world integrates them (``sitl.physics.dynamics``) and the
onboard thrust allocation inverts the same thruster curve (``medusa_onboard.control.inner_loops``).
Body frame: surge u forward, sway v to starboard, yaw rate r positive clockwise seen from
above (NED). Units SI: kg, kg m^2, N, N m, m, s.
"""

from __future__ import annotations

import math

from pydantic import Field

from medusa_onboard.common.config import Model


class Hull(Model):
    """Rigid-body, added-mass and damping coefficients (REFERENCE.md section 3)."""

    m: float = Field(30.0, gt=0, description="mass [kg]")
    iz: float = Field(4.14, gt=0, description="yaw inertia [kg m^2]")
    x_udot: float = -20.0
    y_vdot: float = -30.0
    n_rdot: float = -0.5
    x_u: float = 0.0
    y_v: float = -55.1
    n_r: float = -4.14
    x_uu: float = -27.5
    y_vv: float = -101.0
    n_rr: float = -6.23

    @property
    def m_u(self) -> float:
        return self.m - self.x_udot

    @property
    def m_v(self) -> float:
        return self.m - self.y_vdot

    @property
    def m_r(self) -> float:
        return self.iz - self.n_rdot

    @property
    def m_uv(self) -> float:
        return self.m_u - self.m_v


class Thrusters(Model):
    """Two forward-pointing stern thrusters at (x_pos, -+y_pos) in the body frame.

    Thrust curve F = k_rpm2 * RPM^2 (sign follows RPM), RPM = rpm_per_pct * command[%],
    command clamped to +-max_pct, no thrust below ``dead_zone_pct``; first-order motor
    dynamics with pole ``pole`` [rad/s] after a pure delay ``delay`` [s].
    """

    x_pos: float = -0.25
    y_pos: float = Field(0.15, gt=0, description="lateral arm of each thruster [m]")
    k_rpm2: float = Field(1.77778e-6, gt=0)
    rpm_per_pct: float = Field(45.0, gt=0)
    max_pct: float = Field(100.0, gt=0)
    dead_zone_pct: float = Field(8.6, ge=0)
    pole: float = Field(7.2115, gt=0)
    delay: float = Field(0.345, ge=0)

    @property
    def max_force(self) -> float:
        """Largest thrust of one thruster [N] (36 N for the defaults)."""
        return self.force(self.max_pct)

    def force(self, pct: float) -> float:
        """Static thrust [N] for a command [%] (clamped, with dead zone)."""
        pct = max(-self.max_pct, min(self.max_pct, pct))
        if abs(pct) < self.dead_zone_pct:
            return 0.0
        rpm = self.rpm_per_pct * pct
        return math.copysign(self.k_rpm2 * rpm * rpm, rpm)

    def command(self, force: float) -> float:
        """Inverse of :meth:`force`: command [%] that produces ``force`` [N].

        Forces too small to leave the dead zone map to 0; larger ones are clamped.
        """
        pct = math.sqrt(abs(force) / self.k_rpm2) / self.rpm_per_pct
        if pct < self.dead_zone_pct:
            return 0.0
        return math.copysign(min(pct, self.max_pct), force)


class VehicleModel(Model):
    hull: Hull = Hull()
    thrusters: Thrusters = Thrusters()
