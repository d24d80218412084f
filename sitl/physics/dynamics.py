"""MEDUSA 3-DOF (surge, sway, yaw) dynamics: the world side of the simulator.

Equations (REFERENCE.md section 3), body frame u forward, v starboard, r clockwise::

    m_u u' - m_v v r + d_u u = tau_u
    m_v v' + m_u u r + d_v v = 0
    m_r r' - m_uv u v + d_r r = tau_r
    d_u = -X_u - X_|u|u |u|,  d_v = -Y_v - Y_|v|v |v|,  d_r = -N_r - N_|r|r |r|

Kinematics in local NED [m] (x north, y east), heading psi [rad] (0 north, clockwise)::

    x' = u cos psi - v sin psi + current_n
    y' = u sin psi + v cos psi + current_e
    psi' = r

u, v are velocities through the water; the current [m/s, NED] only adds to the kinematics.

Thrusters: :class:`medusa_onboard.control.vehicle_model.ThrusterDrive` (pure delay, motor lag
on the command, static thrust curve), the one thruster model of the project.

Forces: tau_u = F_port + F_stbd; the thrusters point forward at body y = -+y_pos (port at
y = -y_pos), so tau_r = y_pos (F_port - F_stbd): more port thrust turns the vehicle clockwise
(positive r).

Integration: Heun (explicit trapezoidal RK2) on (x, y, psi, u, v, r), with the thrust at the
start and at the end of the step (both known exactly from the motor state). The fastest hull
mode is the yaw damping, (-N_r + 2 |N_|r|r| |r|) / m_r, about 3.6 1/s at |r| = 1 rad/s (surge
1.8 1/s at 1.6 m/s, sway below 2 1/s at the speeds reached), so lambda dt <= 0.04 at
dt = 0.01 s: RK2 is well inside its stability region and its local error
(lambda dt)^3 / 6 ~ 1e-5 is far below anything the controllers or sensors can see, at half the
cost of RK4. Hot path is plain floats and the math module, a control frame's steps in one
call (``step(..., n=10)``).
"""

from __future__ import annotations

import math

from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.control.vehicle_model import ThrusterDrive, VehicleModel


class MedusaDynamics:
    """State: x, y [m NED], psi [rad], u, v [m/s through water, body], r [rad/s]; attribute access.

    After each :meth:`step` the actuator outputs are readable: ``thrust_port``,
    ``thrust_stbd`` [N, actual force], ``tau_u`` [N], ``tau_r`` [N m]; ``t`` [s] is the
    simulated time since construction. The integrator is deterministic: the same inputs give
    bit-identical states.
    """

    def __init__(
        self,
        model: VehicleModel,
        x: float,
        y: float,
        psi: float,
        u: float = 0.0,
        v: float = 0.0,
        r: float = 0.0,
        dt: float = 0.01,
    ) -> None:
        if not dt > 0.0:
            raise ValueError(f"dt must be positive, got {dt}")
        self.model = model
        self.dt = float(dt)
        self.x = float(x)
        self.y = float(y)
        self.psi = wrap_pi(float(psi))
        self.u = float(u)
        self.v = float(v)
        self.r = float(r)
        self.current_n = 0.0
        self.current_e = 0.0
        self.steps = 0

        h = model.hull
        th = model.thrusters
        # Precomputed constants for the hot path (read from the model, never duplicated).
        self._m_u = h.m_u
        self._m_v = h.m_v
        self._m_r = h.m_r
        self._m_uv = h.m_uv
        self._xu = -h.x_u
        self._xuu = -h.x_uu
        self._yv = -h.y_v
        self._yvv = -h.y_vv
        self._nr = -h.n_r
        self._nrr = -h.n_rr
        self._drive = ThrusterDrive(th, self.dt)
        self._y_pos = th.y_pos

        # Actuator state: the forces at the end of the last step.
        self.thrust_port = 0.0
        self.thrust_stbd = 0.0
        self.tau_u = 0.0
        self.tau_r = 0.0

    # ------------------------------------------------------------------ helpers
    @property
    def t(self) -> float:
        """Simulated time [s] since construction (steps * dt, no drift)."""
        return self.steps * self.dt

    @property
    def delay_steps(self) -> int:
        """Length of the thruster pure delay in steps."""
        return self._drive.delay_steps

    @property
    def pct_port(self) -> float:
        """Port thruster command after delay and motor lag [%]."""
        return self._drive.pct_port

    @property
    def pct_stbd(self) -> float:
        """Starboard thruster command after delay and motor lag [%]."""
        return self._drive.pct_stbd

    @property
    def v_north(self) -> float:
        """Velocity over ground, north component [m/s] (current included)."""
        return self.u * math.cos(self.psi) - self.v * math.sin(self.psi) + self.current_n

    @property
    def v_east(self) -> float:
        """Velocity over ground, east component [m/s] (current included)."""
        return self.u * math.sin(self.psi) + self.v * math.cos(self.psi) + self.current_e

    @property
    def speed_over_ground(self) -> float:
        """Speed over ground [m/s] with the current of the last step."""
        return math.hypot(self.v_north, self.v_east)

    @property
    def course_over_ground(self) -> float:
        """Course over ground [rad, NED, 0 = north, clockwise] in [-pi, pi)."""
        return wrap_pi(math.atan2(self.v_east, self.v_north))

    # ------------------------------------------------------------------ step
    def step(
        self,
        cmd_port: float,
        cmd_stbd: float,
        current_n: float = 0.0,
        current_e: float = 0.0,
        n: int = 1,
    ) -> None:
        """Advance ``n`` steps of dt with thruster commands in % [-100, 100] (clamped).

        ``current_n``, ``current_e`` [m/s, NED]: water current; commands and current are
        held over the ``n`` steps (a control frame: ``n`` calls with n = 1 give the same
        bits).
        """
        drive = self._drive
        y_pos = self._y_pos
        m_u = self._m_u
        m_v = self._m_v
        m_r = self._m_r
        m_uv = self._m_uv
        xu, xuu, yv, yvv, nr, nrr = self._xu, self._xuu, self._yv, self._yvv, self._nr, self._nrr
        dt = self.dt
        h = 0.5 * dt
        cos = math.cos
        sin = math.sin
        x, y, psi, u, v, r = self.x, self.y, self.psi, self.u, self.v, self.r
        # The forces at the start of a step are those at the end of the one before.
        tu0, tr0 = self.tau_u, self.tau_r
        # Delay and motor lag: the forces at the end of each step.
        for fp1, fs1 in drive.run(cmd_port, cmd_stbd, n):
            tu1 = fp1 + fs1  # Thrusters.generalised, written out (a test holds them equal)
            tr1 = y_pos * (fp1 - fs1)

            # Stage 1 (t).
            c = cos(psi)
            s = sin(psi)
            k1x = u * c - v * s + current_n
            k1y = u * s + v * c + current_e
            k1u = (tu0 + m_v * v * r - (xu + xuu * abs(u)) * u) / m_u
            k1v = (-m_u * u * r - (yv + yvv * abs(v)) * v) / m_v
            k1r = (tr0 + m_uv * u * v - (nr + nrr * abs(r)) * r) / m_r

            # Stage 2 (t + dt) on the Euler predictor.
            u2 = u + dt * k1u
            v2 = v + dt * k1v
            r2 = r + dt * k1r
            psi2 = psi + dt * r
            c = cos(psi2)
            s = sin(psi2)
            k2x = u2 * c - v2 * s + current_n
            k2y = u2 * s + v2 * c + current_e
            k2u = (tu1 + m_v * v2 * r2 - (xu + xuu * abs(u2)) * u2) / m_u
            k2v = (-m_u * u2 * r2 - (yv + yvv * abs(v2)) * v2) / m_v
            k2r = (tr1 + m_uv * u2 * v2 - (nr + nrr * abs(r2)) * r2) / m_r

            x = x + h * (k1x + k2x)
            y = y + h * (k1y + k2y)
            psi = wrap_pi(psi + h * (r + r2))
            u = u + h * (k1u + k2u)
            v = v + h * (k1v + k2v)
            r = r + h * (k1r + k2r)
            tu0, tr0 = tu1, tr1

        self.x, self.y, self.psi, self.u, self.v, self.r = x, y, psi, u, v, r
        self.thrust_port = drive.f_port
        self.thrust_stbd = drive.f_stbd
        self.tau_u = tu0
        self.tau_r = tr0
        self.current_n = current_n
        self.current_e = current_e
        self.steps += n
