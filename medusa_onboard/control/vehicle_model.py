"""Physical parameters of a MEDUSA-class vehicle (the DSOR "mred" simulator values).

One place for these numbers and for the thruster model: the SITL world integrates them
(``sitl.physics.dynamics`` steps :class:`ThrusterDrive`) and the onboard thrust allocation
inverts the same thruster curve (``medusa_onboard.control.inner_loops``).
Body frame: surge u forward, sway v to starboard, yaw rate r positive clockwise seen from
above (NED). Units SI: kg, kg m^2, N, N m, m, s.
"""

from __future__ import annotations

import math

from pydantic import Field

from medusa_onboard.common.config import Model


def _clamp(pct: float, limit: float) -> float:
    """``pct`` limited to +-``limit``."""
    return limit if pct > limit else -limit if pct < -limit else float(pct)


def _curve(pct: float, limit: float, dead_zone: float, k: float) -> float:
    """The static thrust curve [N]: command [%] clamped to +-limit, zero inside the dead zone,
    then k pct |pct| (k [N/%^2])."""
    pct = _clamp(pct, limit)
    if -dead_zone < pct < dead_zone:
        return 0.0
    return k * pct * abs(pct)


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
    """Two forward-pointing stern thrusters at (x_pos, -+y_pos) in the body frame: the one
    thruster model of the project.

    Thrust curve F = k_rpm2 * RPM^2 (sign follows RPM), RPM = rpm_per_pct * command[%],
    command clamped to +-max_pct, no thrust below ``dead_zone_pct``; first-order motor
    dynamics with pole ``pole`` [rad/s] after a pure delay ``delay`` [s]. The static curve is
    :meth:`force` (inverted by :meth:`command` for the onboard allocation), the map from the
    two forces to surge force and yaw moment is :meth:`generalised`, and the time response
    (delay, then motor lag, then the curve) is :class:`ThrusterDrive`, which the simulated
    world steps.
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
    def k_pct2(self) -> float:
        """Thrust per squared command [N/%^2]: F = k_pct2 * pct * |pct|."""
        return self.k_rpm2 * self.rpm_per_pct * self.rpm_per_pct

    @property
    def max_force(self) -> float:
        """Largest thrust of one thruster [N] (36 N for the defaults)."""
        return self.force(self.max_pct)

    def force(self, pct: float) -> float:
        """Static thrust [N] for a command [%] (clamped, with dead zone)."""
        return _curve(pct, self.max_pct, self.dead_zone_pct, self.k_pct2)

    def command(self, force: float) -> float:
        """Inverse of :meth:`force`: command [%] that produces ``force`` [N].

        Forces too small to leave the dead zone map to 0; larger ones are clamped.
        """
        pct = math.sqrt(abs(force) / self.k_rpm2) / self.rpm_per_pct
        if pct < self.dead_zone_pct:
            return 0.0
        return math.copysign(min(pct, self.max_pct), force)

    def generalised(self, f_port: float, f_stbd: float) -> tuple[float, float]:
        """(tau_u [N], tau_r [N m]) of the two thrust forces [N]: tau_u = F_p + F_s and,
        the port thruster sitting at body y = -y_pos, tau_r = y_pos (F_p - F_s) (more port
        thrust turns clockwise). ``control.inner_loops.allocate`` inverts this map."""
        return f_port + f_stbd, self.y_pos * (f_port - f_stbd)


class ThrusterDrive:
    """The time response of the two thrusters to their commands, stepped at ``dt`` [s].

    One chain per thruster, command in %:

    1. pure delay ``Thrusters.delay`` as a ring buffer of n = ceil(delay / dt) steps (with a
       1e-9 tolerance), so the modelled delay is never shorter than the real one: 0.345 s at
       dt = 0.01 s is 35 steps = 0.35 s. A command given in step k first acts in step k + n;
    2. first-order motor dynamics ``pole / (s + pole)`` on the *command* (i.e. on the motor
       speed, RPM = rpm_per_pct * command), not on the force, as the public MATLAB MEDUSA
       model does; discretised exactly for a command held over the step (exp(-pole dt));
    3. the static curve :meth:`Thrusters.force` on the lagged command.

    After :meth:`step`: ``pct_port``, ``pct_stbd`` (lagged commands [%]) and ``f_port``,
    ``f_stbd`` (forces [N]). Plain floats on the hot path; deterministic.
    """

    def __init__(self, thrusters: Thrusters, dt: float) -> None:
        self.thrusters = thrusters
        self._max_pct = thrusters.max_pct
        self._dz = thrusters.dead_zone_pct
        self._kf = thrusters.k_pct2
        self._lag_a = 1.0 - math.exp(-thrusters.pole * dt)
        self.delay_steps = max(0, math.ceil(thrusters.delay / dt - 1e-9))
        self._buf_p = [0.0] * self.delay_steps
        self._buf_s = [0.0] * self.delay_steps
        self._buf_i = 0
        self.pct_port = 0.0
        self.pct_stbd = 0.0
        self.f_port = 0.0
        self.f_stbd = 0.0

    def step(self, cmd_port: float, cmd_stbd: float) -> None:
        """Advance one dt with commands [%] (clamped to +-max_pct)."""
        self.run(cmd_port, cmd_stbd, 1)

    def run(self, cmd_port: float, cmd_stbd: float, n: int) -> list[tuple[float, float]]:
        """Advance ``n`` steps of dt with the commands [%] (clamped to +-max_pct) held, and
        return the forces (f_port, f_stbd) [N] at the end of each step.

        The world's hot path (a control frame of every vehicle in one call), so the clamps
        and :func:`_curve` are written out here, the same operations in the same order (a
        test holds ``f_port == Thrusters.force(pct_port)``).
        """
        mp = self._max_pct
        dz = self._dz
        kf = self._kf
        a = self._lag_a
        cmd_port = mp if cmd_port > mp else -mp if cmd_port < -mp else cmd_port
        cmd_stbd = mp if cmd_stbd > mp else -mp if cmd_stbd < -mp else cmd_stbd
        nd = self.delay_steps
        buf_p = self._buf_p
        buf_s = self._buf_s
        i = self._buf_i
        p = self.pct_port
        s = self.pct_stbd
        forces = []
        for _ in range(n):
            if nd:  # the command leaving the buffer was pushed nd steps ago
                d_port = buf_p[i]
                d_stbd = buf_s[i]
                buf_p[i] = cmd_port
                buf_s[i] = cmd_stbd
                i += 1
                if i == nd:
                    i = 0
            else:
                d_port = cmd_port
                d_stbd = cmd_stbd
            p = p + a * (d_port - p)
            s = s + a * (d_stbd - s)
            cp = mp if p > mp else -mp if p < -mp else p
            cs = mp if s > mp else -mp if s < -mp else s
            forces.append((0.0 if -dz < cp < dz else kf * cp * abs(cp),
                           0.0 if -dz < cs < dz else kf * cs * abs(cs)))
        self._buf_i = i
        self.pct_port = p
        self.pct_stbd = s
        if forces:
            self.f_port, self.f_stbd = forces[-1]
        return forces


class Heave(Model):
    """Heave (depth) of a diving MEDUSA-class vehicle: pitch and roll neglected (the
    vehicle stays level, the depth loop is decoupled from surge and yaw).

    No public parameter set of a diving MEDUSA exists; the numbers are chosen, each for a
    reason (docs/decisions.md, "Under water: the world"): the hull's mass; a heave added
    mass and damping equal to the sway ones (a slender body moves across its axis alike up-down and
    sideways); a net buoyancy of +4 N (0.4 kg positive, 1.3 % of the weight: with the
    thrusters off it rises at 0.065 m/s, the safe state of an AUV); two vertical
    thrusters of the project's one thruster model (:class:`Thrusters`: 36 N each).

    z positive down [m], w = z' [m/s]::

        m_w w' + (-Z_w - Z_|w|w |w|) w = tau_w - buoyancy,  m_w = m - Z_wdot
        tau_w = n_vertical F(cmd_vert)
    """

    z_wdot: float = Field(-30.0, le=0, description="heave added mass Z_wdot [kg]")
    z_w: float = Field(-55.1, le=0, description="linear heave damping Z_w [kg/s]")
    z_ww: float = Field(-101.0, le=0, description="quadratic heave damping Z_|w|w [kg/m]")
    buoyancy: float = Field(
        4.0, ge=0, description="net buoyancy, up [N]: it surfaces with thrusters off")
    n_vertical: int = Field(2, ge=1, description="vertical thrusters (Thrusters curve each)")
    max_depth: float = Field(100.0, gt=0, description="rated depth of the hull [m]")


class VehicleModel(Model):
    hull: Hull = Hull()
    thrusters: Thrusters = Thrusters()
    heave: Heave = Heave()
