"""Heave (depth) of a diving vehicle: the world side of the vertical axis.

Equation (:class:`medusa_onboard.control.vehicle_model.Heave`), z positive down [m],
w = z' [m/s], pitch and roll neglected::

    m_w w' + (-Z_w - Z_|w|w |w|) w = tau_w - buoyancy,  m_w = m - Z_wdot
    tau_w = efficiency * n_vertical * F(cmd_vert)

The vertical thrusters are one :class:`~medusa_onboard.control.vehicle_model.ThrusterDrive`
(delay, motor lag, the project's one thrust curve) driven with the same command on both of
its chains, so every vertical thruster gives the force of one chain; ``efficiency`` (1 for
a sound thruster, the ``vertical_thruster`` fault lowers it) scales the thrust.

Integration: Heun on (z, w) with the thrust at both ends of the step, as
:mod:`sitl.physics.dynamics`. The heave damping rate (-Z_w + 2 |Z_|w|w| |w|) / m_w is
below 2 1/s at the speeds reached (|w| < 0.3 m/s), so RK2 at dt = 0.01 s is far inside
its stability region.

Limits: the surface is hard (z >= 0: a surfaced vehicle floats, z = 0 and w = max(w, 0)
after the step); the hull's rated depth ``max_depth`` is not a wall: the vehicle goes on
and the world records it (:attr:`HeaveDynamics.deepest`, :attr:`HeaveDynamics.t_over_max`)
for the controller to answer and the scoring to see. Deterministic: the same inputs give
bit-identical states.

Idle at the surface (z = w = 0, no thrust, and zero commands for longer than the thruster
delay, so the delay line holds only zeros) a step changes nothing but time, and is skipped
exactly: the follower of a surface mission costs no heave arithmetic.
"""

from __future__ import annotations

from medusa_onboard.control.vehicle_model import ThrusterDrive, VehicleModel


class HeaveDynamics:
    """State: z [m, positive down], w [m/s]; ``tau_w`` [N, down] after each :meth:`step`."""

    def __init__(self, model: VehicleModel, z: float = 0.0, w: float = 0.0,
                 dt: float = 0.01) -> None:
        if not dt > 0.0:
            raise ValueError(f"dt must be positive, got {dt}")
        if z < 0.0:
            raise ValueError(f"depth z must be >= 0 (positive down, surface 0), got {z}")
        hv = model.heave
        self.dt = float(dt)
        self.z = float(z)
        self.w = float(w)
        self.max_depth = hv.max_depth
        self._m_w = model.hull.m - hv.z_wdot
        self._zw = -hv.z_w
        self._zww = -hv.z_ww
        self._b = hv.buoyancy
        self._n = hv.n_vertical
        self._drive = ThrusterDrive(model.thrusters, self.dt)
        self.tau_w = 0.0
        self.steps = 0
        self._zero_run = 0  # consecutive zero commands
        self.deepest = self.z
        self.t_over_max: float | None = None  # first time [s] below max_depth

    @property
    def t(self) -> float:
        """Simulated time [s] since construction."""
        return self.steps * self.dt

    @property
    def pct_vert(self) -> float:
        """Vertical thruster command after delay and motor lag [%]."""
        return self._drive.pct_port

    def _accel(self, w: float, tau: float) -> float:
        return (tau - self._b - (self._zw + self._zww * abs(w)) * w) / self._m_w

    def step(self, cmd_vert: float, efficiency: float = 1.0) -> None:
        """Advance one dt with the vertical command [%, + pushes down] (clamped), the
        thrust scaled by ``efficiency`` (0..1)."""
        if cmd_vert == 0.0:
            self._zero_run += 1
            if (self._zero_run > self._drive.delay_steps and self.z == 0.0 and self.w == 0.0
                    and self.tau_w == 0.0 and self._drive.pct_port == 0.0):
                self.steps += 1  # floating idle: the full step would give these states
                return
        else:
            self._zero_run = 0
        tau0 = self.tau_w
        drive = self._drive
        drive.step(cmd_vert, cmd_vert)
        tau1 = efficiency * self._n * drive.f_port
        dt = self.dt
        z, w = self.z, self.w
        k1w = self._accel(w, tau0)
        w2 = w + dt * k1w
        k2w = self._accel(w2, tau1)
        h = 0.5 * dt
        z = z + h * (w + w2)
        w = w + h * (k1w + k2w)
        if z <= 0.0:  # the surface: it floats
            z = 0.0
            w = max(w, 0.0)
        self.z = z
        self.w = w
        self.tau_w = tau1
        self.steps += 1
        if z > self.deepest:
            self.deepest = z
        if z > self.max_depth and self.t_over_max is None:
            self.t_over_max = self.t
