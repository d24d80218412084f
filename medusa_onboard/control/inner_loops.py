"""Surge and yaw inner loops of a MEDUSA plus thrust allocation (pure, no I/O, no clock).

Input: a surge reference u_ref [m/s, body, through water] and a heading reference psi_ref
[rad, NED, 0 = north, clockwise], as the formation controller commands them at 10 Hz (psi_ref
may jump by up to 90 deg). Output: thruster commands [%] for the port and starboard stern
thrusters. The caller runs :meth:`InnerLoops.step` at its own rate (DSOR: 10 Hz) and passes dt.

Structure of both loops (two degrees of freedom):

1. a *reference model* turns the raw reference into a smooth, feasible desired motion;
2. a *feed-forward* from the hull model (vehicle_model.Hull) produces that motion;
3. a *feedback* PI / PID acts on the error to the desired motion *delayed* by
   ``ref_delay`` (default: thruster delay + 1 / motor pole = 0.484 s), the time it takes a
   thrust command to show in the motion. Without it the feedback sees the known actuator lag
   as an error and pushes harder: measured, the yaw rate then overshoots its limit by up to
   50 % instead of 30 %, and a 0 -> 0.3 m/s step overshoots 2.5 % and takes 11 s instead of
   4.4 s to settle within 2 % (heading steps at 1 m/s overshoot a little less: 1.3 vs 2.4 deg).

Surge: first-order reference model u_d' = (u_ref - u_d) / ``surge_ref_tc`` (u_ref clamped to
[``u_ref_min``, ``u_ref_max``]); feed-forward m_u u_d' + d_u(u_d) u_d; PI on
u_d(t - ref_delay) - u limited to +-``surge_err_limit``. Output limited to what the two
thrusters can push (2 x max_force); anti-windup: the integrator is frozen while the output is
saturated in the direction of the error and its force is clamped to +-``surge_int_limit``.

Yaw: second-order reference model (``yaw_ref_wn``, ``yaw_ref_zeta``) on psi_d, r_d whose rate
is clamped to r_max = max(|u|, ``turn_speed_floor``) / ``r_min`` (u measured). This is where
the turning-radius limit |r| <= u / R_min lives (R_min = 5 m, DSOR's successor stack); the
floor lets a vehicle at rest still turn. Shaping the reference (rather than a cascaded rate
loop) keeps the reference always reachable, so a 90 deg jump of psi_ref never saturates the
loop, and keeps DSOR's single heading PID. The limit is on the reference: the measured rate
overshoots r_max transiently when a turn starts (peak 1.18 r_max at 0.5 m/s, 1.29 r_max at
0.3 m/s); ``yaw_ref_acc_max`` (off by default) trades that for slower turns. When psi_ref
moves by no more than r_max dt per call (an arc) its rate is fed into the reference model
(``yaw_ref_rate_ff``), so a steady turn is tracked without the 2 zeta / wn lag of a plain
second-order filter (30 m arc at 0.5 m/s: 0.36 deg instead of 2.3 deg); a jump feeds no rate.
Feed-forward:
m_r r_d' + d_r(r_d) r_d - m_uv u v_ss, where v_ss is the steady sway of a turn at (u, r_d)
(from m_u u r + d_v(v) v = 0, closed form) and -m_uv u v_ss its Munk moment. PID in degrees
(DSOR's units): P and I on the wrapped error psi_d(t - ref_delay) - psi, limited to
+-``yaw_err_limit_deg``; D on r_d(t - ref_delay) - r (derivative on the measured rate for a
constant reference, no kick when psi_ref jumps) with gain kd + c |m_uv| m_u u^2 / (-Y_v).
The speed-scheduled part cancels the fraction c = ``yaw_munk_comp`` of the destabilising
Munk moment: with linear sway damping the hull is directionally unstable above
u = 0.675 m/s (|m_uv| m_u u^2 / (-Y_v) > -N_r). Torque limit +-``yaw_torque_limit``,
integrator frozen while saturated in the direction of the error and clamped to
+-``yaw_int_limit``.

Gains. DSOR's values (REFERENCE.md section 3) are kept in :meth:`InnerLoopGains.dsor`. On
MedusaDynamics their heading loop (kp 0.3 N m/deg, kd 0.02 N m/(deg/s)) does not settle: it
limit-cycles with 45 / 53 / 63 deg peak to peak at 0.3 / 0.5 / 0.7 m/s, period about 4 s.
The cause is the 0.345 s thruster delay: with no delay the same gains settle (34 deg peak for
a 30 deg step), with 0.2 s they already cycle at 21 deg peak to peak. The defaults are tuned
on the linearised loop (delay 0.345 s + 0.05 s for the 10 Hz hold as a 5th-order Pade
approximant, motor pole, sway-yaw coupling): kp 0.1 N m/deg, kd 0.08 N m/(deg/s),
ki 0.002 N m/(deg s), c = 0.5 give a worst closed-loop damping ratio of 0.42 over
u = 0..1 m/s, stay stable up to 1.5 m/s, and stay stable with 0.15 s of extra delay (e.g. a
5 Hz AHRS). DSOR's surge PI (kp 6.034, ki 0.997) is kept. DSOR clamps the speed reference to
+-0.7 m/s; the default clamp is [0, 1.5] m/s (the papers' top speed) so that 1.0 m/s can be
tracked; the vehicle does not go astern unless ``u_ref_min`` is set negative. Measured step
responses are in tests/test_inner_loops.py.

Thrust allocation, :func:`allocate`: inverse of the 2x2 map tau_u = F_p + F_s,
tau_r = y_pos (F_p - F_s) (port thruster at body y = -y_pos; more port thrust turns
clockwise); if a thruster would exceed its max force the whole force vector is scaled down
(direction kept), then forces -> % with :meth:`Thrusters.command`.
"""

from __future__ import annotations

import math
from collections import deque

from pydantic import Field

from medusa_onboard.common.angles import sat, wrap_pi
from medusa_onboard.common.config import Model
from medusa_onboard.control.vehicle_model import Thrusters, VehicleModel

DEG = 180.0 / math.pi


class InnerLoopGains(Model):
    """Inner-loop gains and limits. Yaw gains act on degrees (DSOR's units)."""

    # Surge: reference model + feed-forward + PI [N per m/s] on the speed error.
    surge_kp: float = Field(6.034, ge=0, description="surge P gain [N/(m/s)]")
    surge_ki: float = Field(0.997, ge=0, description="surge I gain [N/(m/s)/s]")
    surge_err_limit: float = Field(0.2, gt=0, description="speed error limit [m/s]")
    surge_int_limit: float = Field(10.0, ge=0, description="limit of the integral term's force [N]")
    surge_ff: bool = Field(True, description="model feed-forward m_u u_d' + d_u(u_d) u_d")
    surge_ref_tc: float = Field(
        1.0, ge=0, description="time constant of the speed reference model [s] (0 = none)"
    )
    u_ref_min: float = Field(0.0, ge=-1.5, le=0.0, description="speed reference clamp [m/s]")
    u_ref_max: float = Field(1.5, gt=0.0, le=1.6, description="speed reference clamp [m/s]")

    # Yaw: reference model + feed-forward + PID [N m per deg] on the heading error.
    yaw_kp: float = Field(0.1, ge=0, description="yaw P gain [N m/deg]")
    yaw_ki: float = Field(0.002, ge=0, description="yaw I gain [N m/(deg s)]")
    yaw_kd: float = Field(0.08, ge=0, description="yaw D gain [N m/(deg/s)]")
    yaw_torque_limit: float = Field(14.0, gt=0, description="yaw torque limit [N m]")
    yaw_err_limit_deg: float = Field(60.0, gt=0, le=180, description="heading error limit [deg]")
    yaw_int_limit: float = Field(2.0, ge=0, description="limit of the integral term's torque [N m]")
    yaw_ff: bool = Field(True, description="model feed-forward m_r r_d' + d_r(r_d) r_d")
    yaw_munk_comp: float = Field(
        0.5, ge=0, le=2, description="fraction of the Munk moment cancelled by rate feedback"
    )
    yaw_ref_wn: float = Field(
        1.0, ge=0, description="natural frequency of the heading reference model [rad/s]"
    )
    yaw_ref_zeta: float = Field(1.0, gt=0, description="damping of the heading reference model")
    yaw_ref_acc_max: float = Field(
        0.0, ge=0, description="yaw acceleration limit of the reference model [rad/s^2], 0 = none"
    )
    yaw_ref_rate_ff: bool = Field(
        True, description="feed the rate of a feasibly moving psi_ref into the reference model"
    )

    # Turning-rate limit |r_d| <= max(|u|, turn_speed_floor) / r_min.
    r_min: float = Field(5.0, gt=0, description="minimum turning radius R_min [m]")
    turn_speed_floor: float = Field(
        0.25, ge=0, description="speed used for the rate limit when slower [m/s]"
    )
    ref_delay: float | None = Field(
        None,
        ge=0,
        description="delay [s] of the reference the feedback compares with; None = thruster "
        "delay + 1/pole of the vehicle model",
    )

    @classmethod
    def dsor(cls) -> InnerLoopGains:
        """DSOR's MEDUSA inner loops (REFERENCE.md section 3) in this structure.

        Their gains and limits, their +-0.7 m/s speed clamp, the drag feed-forward only, no
        reference models (the heading reference only slews at u / R_min), no delayed
        comparison and no Munk compensation. Kept for comparison: on MedusaDynamics (0.345 s
        delay included) the heading loop does not settle; it limit-cycles (module doc).
        """
        return cls(
            surge_kp=6.034,
            surge_ki=0.997,
            surge_err_limit=0.2,
            surge_ref_tc=0.0,
            u_ref_min=-0.7,
            u_ref_max=0.7,
            yaw_kp=0.3,
            yaw_ki=0.001,
            yaw_kd=0.02,
            yaw_torque_limit=14.0,
            yaw_err_limit_deg=60.0,
            yaw_munk_comp=0.0,
            yaw_ref_wn=0.0,
            ref_delay=0.0,
        )


def allocate(tau_u: float, tau_r: float, thrusters: Thrusters,
             f_max: float | None = None) -> tuple[float, float]:
    """Pseudo-inverse of the 2x2 allocation; if a thruster would exceed its max force the
    whole force vector is scaled down (REFERENCE.md); forces -> % via Thrusters.command().

    tau_u [N] surge force, tau_r [N m] yaw torque (positive clockwise). Returns
    (cmd_port, cmd_stbd) in %. ``f_max``: ``thrusters.max_force`` when the caller keeps it
    (the inner loops, at 10 Hz), else computed here.
    """
    half_arm = 0.5 / thrusters.y_pos
    f_port = 0.5 * tau_u + half_arm * tau_r
    f_stbd = 0.5 * tau_u - half_arm * tau_r
    if f_max is None:
        f_max = thrusters.max_force
    big = max(abs(f_port), abs(f_stbd))
    if big > f_max:
        k = f_max / big
        f_port *= k
        f_stbd *= k
    return thrusters.command(f_port), thrusters.command(f_stbd)


class InnerLoops:
    """Surge and yaw inner loops with reference models and thrust allocation (module doc).

    After each :meth:`step` the last values are readable for logging: ``tau_u_cmd`` [N],
    ``tau_r_cmd`` [N m] (after limits, before allocation), ``u_err`` [m/s] (clamped u_ref minus
    u), ``psi_err`` [rad] (wrapped psi_ref - psi), and the reference-model states ``u_d``
    [m/s], ``psi_d`` [rad], ``r_d`` [rad/s].
    """

    def __init__(self, gains: InnerLoopGains, model: VehicleModel) -> None:
        self.gains = gains
        self.model = model
        g = gains
        h = model.hull
        th = model.thrusters
        self._thrusters = th
        self._f_max = th.max_force
        self._tau_u_max = 2.0 * self._f_max
        self._m_u = h.m_u
        self._m_r = h.m_r
        # Hull damping coefficients for the feed-forwards (positive numbers).
        self._du_lin = -h.x_u
        self._du_quad = -h.x_uu
        self._dr_lin = -h.n_r
        self._dr_quad = -h.n_rr
        # Speed-scheduled rate feedback cancelling the fraction yaw_munk_comp of the Munk
        # moment -m_uv u v_ss, v_ss = -m_u u r / d_v(0) (linear sway damping), per u^2
        # [N m s/rad / (m/s)^2]. Only a destabilising moment (m_uv < 0, the MEDUSA case).
        self._munk = g.yaw_munk_comp * max(0.0, -h.m_uv) * h.m_u / -h.y_v if h.y_v < 0.0 else 0.0
        self._m_uv = h.m_uv
        self._yv = -h.y_v
        self._yvv = -h.y_vv
        self._inv_rmin = 1.0 / g.r_min
        self.ref_delay = g.ref_delay if g.ref_delay is not None else th.delay + 1.0 / th.pole
        self.reset()

    def reset(self) -> None:
        """Forget integrators and reference models (the next step starts from the state)."""
        self._surge_int = 0.0  # integral of the limited speed error [m]
        self._yaw_int = 0.0  # integral of the limited heading error [deg s]
        self._started = False
        self._psi_ref_prev: float | None = None
        self._t = 0.0  # time since reset [s], sum of the dt passed in (only for the delay)
        self._hist: deque[tuple[float, float, float, float]] = deque()
        self.u_d = 0.0
        self.psi_d = 0.0
        self.r_d = 0.0
        self.tau_u_cmd = 0.0
        self.tau_r_cmd = 0.0
        self.u_err = 0.0
        self.psi_err = 0.0

    def _sway_ss(self, ur: float) -> float:
        """Steady sway [m/s] of a turn with u * r = ``ur``: m_u u r + (d_vl + d_vq |v|) v = 0."""
        a, b = self._yv, self._yvv
        q = self._m_u * abs(ur)
        if b > 0.0:  # |v| = (sqrt(a^2 + 4 b q) - a) / (2 b), in a cancellation-free form
            mag = 2.0 * q / (math.sqrt(a * a + 4.0 * b * q) + a)
        elif a > 0.0:
            mag = q / a
        else:  # no sway damping: no steady state, no feed-forward of it
            return 0.0
        return -math.copysign(mag, ur)

    def _delayed(self) -> tuple[float, float, float]:
        """Reference-model state (u_d, psi_d, r_d) ``ref_delay`` seconds ago (interpolated)."""
        hist = self._hist
        target = self._t - self.ref_delay
        while len(hist) > 1 and hist[1][0] <= target:
            hist.popleft()
        t0, u0, p0, r0 = hist[0]
        if len(hist) == 1 or t0 >= target:  # start-up: not that much history yet
            return u0, p0, r0
        t1, u1, p1, r1 = hist[1]
        f = (target - t0) / (t1 - t0)
        return u0 + f * (u1 - u0), wrap_pi(p0 + f * wrap_pi(p1 - p0)), r0 + f * (r1 - r0)

    def step(
        self, dt: float, u_ref: float, psi_ref: float, u: float, psi: float, r: float
    ) -> tuple[float, float]:
        """Return (cmd_port, cmd_stbd) in % for surge ref [m/s] and heading ref [rad].

        dt [s] since the previous call (> 0); u [m/s] measured surge, psi [rad] measured
        heading, r [rad/s] measured yaw rate (clockwise positive).
        """
        if not dt > 0.0:
            raise ValueError(f"dt must be positive, got {dt}")
        g = self.gains
        if not self._started:
            self._started = True
            self.u_d = u
            self.psi_d = psi
            self.r_d = 0.0

        # ---------------- reference models
        ur = min(g.u_ref_max, max(g.u_ref_min, u_ref))
        if g.surge_ref_tc > 0.0:
            du = (1.0 - math.exp(-dt / g.surge_ref_tc)) * (ur - self.u_d)
            a_u = du / dt
            self.u_d += du
        else:
            a_u = 0.0
            self.u_d = ur
        u_d = self.u_d

        r_max = max(abs(u), g.turn_speed_floor) * self._inv_rmin
        r_old = self.r_d
        e_ref = wrap_pi(psi_ref - self.psi_d)
        # Rate of the raw reference when it moves feasibly (an arc), 0 when it jumps.
        d_ref = wrap_pi(psi_ref - self._psi_ref_prev) if self._psi_ref_prev is not None else 0.0
        self._psi_ref_prev = psi_ref
        r_raw = d_ref / dt if g.yaw_ref_rate_ff and abs(d_ref) <= r_max * dt else 0.0
        wn = g.yaw_ref_wn
        if wn > 0.0:
            acc = wn * wn * e_ref + 2.0 * g.yaw_ref_zeta * wn * (r_raw - r_old)
            if g.yaw_ref_acc_max > 0.0:
                acc = sat(acc, g.yaw_ref_acc_max)
            r_new = sat(r_old + dt * acc, r_max)
        else:  # pure slew: as fast as the rate limit allows
            r_new = sat(e_ref / dt, r_max)
        a_r = (r_new - r_old) / dt if wn > 0.0 else 0.0
        self.r_d = r_new
        self.psi_d = wrap_pi(self.psi_d + r_new * dt)
        self._t += dt
        self._hist.append((self._t, u_d, self.psi_d, r_new))
        u_dd, psi_dd, r_dd = self._delayed()

        # ---------------- surge: feed-forward + PI on the delayed reference
        e_u = sat(u_dd - u, g.surge_err_limit)
        ff_u = self._m_u * a_u + (self._du_lin + self._du_quad * abs(u_d)) * u_d
        if not g.surge_ff:
            ff_u = 0.0
        i_new = self._surge_int + e_u * dt
        if g.surge_ki > 0.0:
            i_new = sat(i_new, g.surge_int_limit / g.surge_ki)
        tau_u = ff_u + g.surge_kp * e_u + g.surge_ki * i_new
        tmax = self._tau_u_max
        if tau_u > tmax or tau_u < -tmax:
            tau_u = sat(tau_u, tmax)
            if e_u * tau_u <= 0.0:  # integrating pulls out of saturation: allowed
                self._surge_int = i_new
        else:
            self._surge_int = i_new

        # ---------------- yaw: feed-forward + PID (degrees) on the delayed reference
        e_deg = sat(wrap_pi(psi_dd - psi) * DEG, g.yaw_err_limit_deg)
        v_ss = self._sway_ss(u * r_new)
        ff_r = (
            self._m_r * a_r
            + (self._dr_lin + self._dr_quad * abs(r_new)) * r_new
            - self._m_uv * u * v_ss
        )
        if not g.yaw_ff:
            ff_r = 0.0
        yi_new = self._yaw_int + e_deg * dt
        if g.yaw_ki > 0.0:
            yi_new = sat(yi_new, g.yaw_int_limit / g.yaw_ki)
        tau_r = (
            ff_r
            + g.yaw_kp * e_deg
            + (g.yaw_kd * DEG + self._munk * u * u) * (r_dd - r)
            + g.yaw_ki * yi_new
        )
        tl = g.yaw_torque_limit
        if tau_r > tl or tau_r < -tl:
            tau_r = sat(tau_r, tl)
            if e_deg * tau_r <= 0.0:
                self._yaw_int = yi_new
        else:
            self._yaw_int = yi_new

        self.tau_u_cmd = tau_u
        self.tau_r_cmd = tau_r
        self.u_err = ur - u
        self.psi_err = wrap_pi(psi_ref - psi)
        return allocate(tau_u, tau_r, self._thrusters, self._f_max)
