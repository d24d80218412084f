"""Depth inner loop of a diving MEDUSA: the vertical thrusters' command (pure, no I/O, no clock).

Beside the surge and yaw loops of ``control.inner_loops``, with the same two-degree-of-freedom
structure. z [m] positive down (0 = surface), w = z' [m/s]; the heave model is
``vehicle_model.Heave``: m_w w' + (-Z_w - Z_|w|w |w|) w = tau_w - buoyancy,
tau_w = n_vertical F(cmd_vert), a positive command pushes down.

1. *Reference model* on (z_d, w_d): the raw reference (z_ref, w_ref) of the depth plan is
   flown, not jumped: the desired rate is w_ref + sign(e) min(w_max, k_ref |e|,
   sqrt(2 a_max |e|)) with e = z_ref - z_d (the square root brakes in time at a_max, so a
   step does not overshoot in the reference), clamped to +-w_max, and w_d moves towards it
   by at most a_max dt per step.
2. *Feed-forward* from the heave model: m_w a_d + (-Z_w - Z_|w|w |w_d|) w_d + buoyancy (the
   net buoyancy is pushed down all the time a depth is held: 4 N = 23.6 % per thruster).
3. *Feedback* PID on the depth reading: P and I on z_d - z (limited to +-``err_limit``), D on
   w_d - w_hat, w_hat the depth reading differentiated through a first-order filter
   (``rate_filter_tc``). Anti-windup: the integrator is frozen while the output saturates in
   the direction of the error, and its force is clamped to +-``int_limit``.

The force is shared by the n_vertical thrusters and turned into % by the ``Thrusters`` curve
inverse (:meth:`Thrusters.command`); it is limited to what they can push. After each
:meth:`DepthControl.step` the state is readable: ``z_d``, ``w_d``, ``err`` (z_d - z [m]),
``tau_cmd`` [N], ``saturated`` (the force was clamped). Measured on the simulated heave in
tests/test_depth_control.py.
"""

from __future__ import annotations

import math

from pydantic import Field

from medusa_onboard.common.angles import sat
from medusa_onboard.common.config import Model
from medusa_onboard.control.vehicle_model import VehicleModel


def vertical_speed(model: VehicleModel, thrust_fraction: float, down: bool) -> float:
    """Terminal vertical speed [m/s] with the vertical thrusters at ``thrust_fraction`` of
    their maximum command: solves (-Z_w) w + (-Z_|w|w) w^2 = n F(fraction max_pct) -+ buoyancy
    (down: the buoyancy opposes, up: it helps). 0 if the thrust cannot beat the buoyancy."""
    hv = model.heave
    f = hv.n_vertical * model.thrusters.force(thrust_fraction * model.thrusters.max_pct)
    net = f - hv.buoyancy if down else f + hv.buoyancy
    if net <= 0.0:
        return 0.0
    a, b = -hv.z_w, -hv.z_ww
    if b > 0.0:
        return 2.0 * net / (math.sqrt(a * a + 4.0 * b * net) + a)
    return net / a if a > 0.0 else math.inf


class DepthControlGains(Model):
    """Depth loop gains and limits (tuned on the default Heave, tests/test_depth_control.py)."""

    w_max: float = Field(
        0.3, gt=0,
        description="vertical speed limit of the reference [m/s]: 70 % of the 0.43 m/s the "
        "vehicle dives at 80 % thrust, so the feedback keeps about 40 % of the thrust")
    a_max: float = Field(
        0.05, gt=0,
        description="vertical acceleration limit of the reference [m/s^2]: m_w a_max = 3 N, "
        "under 5 % of the thrust, so a step's start and stop never saturate")
    k_ref: float = Field(
        0.5, gt=0,
        description="gain of the reference's final approach [1/s]: a 2 s time constant, "
        "slower than the closed loop (about 1 rad/s) so the vehicle tracks it")
    kp: float = Field(30.0, ge=0, description="P gain [N/m]")
    ki: float = Field(
        3.0, ge=0,
        description="I gain [N/(m s)]: takes up a buoyancy or thruster-curve error")
    kd: float = Field(
        40.0, ge=0,
        description="D gain on the rate error [N/(m/s)]; with -Z_w 55 kg/s it damps the "
        "0.48 s of thruster delay and motor lag")
    err_limit: float = Field(
        3.0, gt=0,
        description="limit of the depth error P and I act on [m]: kp x 3 m = 90 N, over "
        "the 72 N of thrust, so a vehicle that cannot hold its depth saturates the command "
        "(what the depth supervisor's thruster check looks for)")
    int_limit: float = Field(
        10.0, ge=0,
        description="limit of the integral term's force [N]: 2.5 x the buoyancy, the model "
        "error it may have to cover")
    rate_filter_tc: float = Field(
        0.5, gt=0,
        description="time constant of the filter differentiating the depth reading [s]: "
        "2 cm of pressure-sensor noise at 10 Hz gives about 0.1 m/s of rate noise")
    feedforward: bool = Field(True, description="heave-model feed-forward (buoyancy, damping)")


class DepthControl:
    """Depth inner loop (module doc). :meth:`step` returns the vertical command [%]."""

    def __init__(self, gains: DepthControlGains, model: VehicleModel) -> None:
        self.gains = gains
        self.model = model
        hv = model.heave
        self._m_w = model.hull.m - hv.z_wdot
        self._d_lin = -hv.z_w
        self._d_quad = -hv.z_ww
        self._buoy = hv.buoyancy
        self._n = hv.n_vertical
        self._th = model.thrusters
        self.tau_max = self._n * model.thrusters.max_force
        self.reset()

    def reset(self) -> None:
        """Forget the integrator, the rate filter and the reference model (the next step
        starts from the reading)."""
        self._int = 0.0  # integral of the limited depth error [m s]
        self._z_prev: float | None = None
        self.w_hat = 0.0
        self.z_d = 0.0
        self.w_d = 0.0
        self.err = 0.0
        self.tau_cmd = 0.0
        self.saturated = False

    def _reference(self, dt: float, z_ref: float, w_ref: float) -> float:
        """Advance (z_d, w_d) by dt; return the reference acceleration [m/s^2]."""
        g = self.gains
        e = z_ref - self.z_d
        mag = min(g.w_max, g.k_ref * abs(e), math.sqrt(2.0 * g.a_max * abs(e)))
        w_t = sat(w_ref + math.copysign(mag, e), g.w_max)
        w_new = self.w_d + sat(w_t - self.w_d, g.a_max * dt)
        a = (w_new - self.w_d) / dt
        self.w_d = w_new
        self.z_d += w_new * dt
        return a

    def step(self, dt: float, z_ref: float, w_ref: float, z: float) -> float:
        """Vertical thrusters' command [%, positive pushes down] for the reference depth
        ``z_ref`` [m] moving at ``w_ref`` [m/s] and the depth reading ``z`` [m]; ``dt`` [s]
        since the previous call (> 0)."""
        if not dt > 0.0:
            raise ValueError(f"dt must be positive, got {dt}")
        g = self.gains
        if self._z_prev is None:  # start: the reference leaves from where the vehicle is
            self._z_prev = z
            self.z_d = z
            self.w_d = 0.0
        else:
            raw = (z - self._z_prev) / dt
            self._z_prev = z
            self.w_hat += (1.0 - math.exp(-dt / g.rate_filter_tc)) * (raw - self.w_hat)
        a_d = self._reference(dt, z_ref, w_ref)
        w_d = self.w_d
        ff = 0.0
        if g.feedforward:
            ff = self._m_w * a_d + (self._d_lin + self._d_quad * abs(w_d)) * w_d + self._buoy
        e = sat(self.z_d - z, g.err_limit)
        i_new = self._int + e * dt
        if g.ki > 0.0:
            i_new = sat(i_new, g.int_limit / g.ki)
        tau = ff + g.kp * e + g.ki * i_new + g.kd * (w_d - self.w_hat)
        self.saturated = abs(tau) > self.tau_max
        if self.saturated:
            tau = sat(tau, self.tau_max)
            if e * tau <= 0.0:  # integrating pulls out of saturation: allowed
                self._int = i_new
        else:
            self._int = i_new
        self.err = self.z_d - z
        self.tau_cmd = tau
        return self._th.command(tau / self._n)
