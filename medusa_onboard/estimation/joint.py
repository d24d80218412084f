"""Joint range-only estimator: the follower's position relative to the leaders (an EKF).

Instead of one filter per range (``range_filter``) and a per-leader outlier window
(``outlier``), one extended Kalman filter estimates where the follower is in the formation
and predicts both ranges from it, so a range from one leader also corrects the other's
prediction, the follower's own motion carries the estimate through losses, and an outlier
is judged against the whole state.

Frame (the *formation frame*): origin at the leaders' midpoint, x along the formation
heading ``psi_f`` (NED, clockwise from north), y to starboard, metres. The port leader
(``leaders[0]``, sysid 2) is at ``p2 = (0, -d/2)``, the starboard one (``leaders[1]``, sysid
3) at ``p3 = (0, +d/2)``; the follower's goal is ``(-sqrt(3)/2 d, 0)``, where both ranges
are ``d``. A NED offset ``(dn, de)`` is ``(cos psi_f dn + sin psi_f de, -sin psi_f dn +
cos psi_f de)`` in this frame.

State ``x = (qx, qy, bx, by)``: the follower's position ``q`` [m] and a velocity bias ``b``
[m/s] that absorbs the water current and the speed sensor's error. Process model, with
the follower's surge speed ``u`` [m/s] and heading ``psi`` [rad], the formation heading
``psi_f`` [rad] and turn rate ``omega`` [rad/s] (the heading filter of the piggybacked
headings) and the planned formation speed ``v_f`` [m/s]:

    qx' = u cos(psi - psi_f) - v_f + omega qy + bx
    qy' = u sin(psi - psi_f) - omega qx + by
    bx' = omega by + white noise
    by' = -omega bx + white noise

(the midpoint moves at ``v_f`` along ``psi_f``; the frame turns at ``omega``, so a fixed
NED point drifts by ``(omega qy, -omega qx)`` in it, and a velocity fixed in NED, the
water current, turns the same way: through a turn the bias keeps pointing where the
current goes, so it need not be learnt again on every leg). The model is linear in the state;
inputs are held over each step (zero-order hold) and the step is integrated exactly
(:func:`transition`). Process noise: white velocity on ``q`` [m^2/s] and white
acceleration on ``b`` [m^2/s^3], the frame's rotation over one step (|omega dt| < 1e-3)
neglected in ``Q``; and the error of the turn-rate input, which the lever arm turns into
a velocity error ``d_omega (qy, -qx)`` (at the goal, ``d_omega L`` to the side: the heading
filter's rate is the noisiest input), as white noise on ``omega``.

Measurements: slant ranges ``z_i = sqrt(|q - p_i|^2 + dz^2)`` [m] between the transducers,
``dz`` [m] the known vertical offset (the follower's depth from its pressure sensor minus
the leader's transducer depth, positive down; 0 at the surface, where ``z_i = |q - p_i|``
with the 2-D computation of before, bit for bit), dated at the exchange midpoint. The
state, the formation and :meth:`JointRangeFilter.ranges` stay horizontal: depth is
measured, not estimated, and the formation is a horizontal triangle. The Jacobian is
``H = [(q - p_i)' / z_i, 0, 0]`` (:func:`range_and_jacobian`): its horizontal part has the
length ``h / z_i`` (h the horizontal distance), so a range carries less horizontal
information the steeper it is, and none straight under the leader (h = 0, H = 0: the
update leaves the state and covariance as they were, no NaN). The offset's variance
``dz_var`` [m^2] enters the range's through ``dz / z_i`` (the slant range's derivative in
dz), and near the vertical the slant range's curvature along the horizontal direction
``u`` (``dz^2 / z_i^3``, 0 at the surface) adds its second-order term
``(dz^2 / z_i^3)^2 (u' P u)^2 / 2``
(:func:`~medusa_onboard.estimation.slant.measurement_variance`): where the horizontal
uncertainty is large against the geometry, a linearised range would claim information it
does not hold. A range shorter than ``|dz|`` fits no horizontal position: it is a short
range like any other (inflation below). The filter keeps a short history of states and
inputs (``history`` s) and fuses a range at its own time, then re-propagates the later
steps. The update is the EKF's in Joseph form (filterpy's
``KalmanFilter.update`` on the linearised measurement), iterated (IEKF: relinearised at the
new estimate) for the first ranges and after a re-acquisition.

Gate (multipath only lengthens a path): a range longer than predicted by more than
``gate_sigmas sqrt(S)`` and ``gate_min_excess``, or by more than ``gate_max_excess``
whatever ``S`` (so the gate does not open as the covariance grows over losses), is
rejected. One *shorter* by more than ``gate_sigmas sqrt(S)`` cannot be multipath, so it is
evidence against the state: the position covariance is inflated until the innovation is
``inflate_sigmas sqrt(S)``, and it is fused (slant ranges: the position variances grow by
at most what they would at the surface, ``(y / inflate_sigmas)^2``; the part of the
innovation a horizontal move cannot explain near the vertical is put on the range's
variance instead, :meth:`JointRangeFilter._inflated`). The gate, the inflation and the
bounded step below are all in slant-range units. After ``max_rejections`` rejections in a row
from one leader the next long range is inflated for and fused the same way; the first
``ungated_first`` ranges are fused without the gate. A long range inside the gate moves
the predicted range by at most ``long_step_max`` (its variance is raised until the step
``HPH' y / S`` is that): with a wide covariance (after losses, after the start) the plain
update takes most of an innovation, and a multipath excess of 2 m is inside a gate of
3 sqrt(S); a real drift is followed over a few ranges instead of one (a Huber-like bound
on the long side only, multipath being one-sided). With that bound, a range beyond
``gate_max_excess`` but inside ``gate_sigmas sqrt(S)`` takes the bounded step instead of
being rejected: when the covariance has really grown (ranges of one leader rejected, its
direction unobserved), rejecting the true ranges that say so only lets it grow further,
while an outlier there moves the estimate by ``long_step_max`` at most
(``long_step_max = inf``: the cap rejects, as before). Bounded steps count with the
rejections toward ``max_rejections``: a run of long ranges from one leader says the state
is wrong, and the next long one is forced, if its excess agrees with the previous long
one's within ``force_agreement`` (a wrong state gives the same excess again; multipath
gives a random one, and forcing a +10 m multipath range in wrecked the estimate); a long
range inside the gate that agrees so with such a run takes the plain update.

The prior is the goal (behind the leaders): ranges alone cannot tell it from its mirror in
front of them, the prior picks the right one when the follower does start near it. The
follower (``robust_start``, the default) starts the filter instead at the position and
covariance of an outlier-robust batch fit of the first ranges
(:mod:`medusa_onboard.estimation.start_fit`) once that fit has excluded the mirror; no
range skips the gate then.

filterpy (scipy, about 1 s) is imported where the first filter is built, so reading a
configuration (``JointConfig``) does not pay for it. No I/O, no clock: time is an argument.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from pydantic import Field, model_validator

from medusa_onboard.common.config import Model
from medusa_onboard.estimation.slant import measurement_variance

SQRT3_2 = math.sqrt(3.0) / 2.0


class JointConfig(Model):
    """Tuning of the joint estimator (:class:`JointRangeFilter`)."""

    position_noise: float = Field(
        0.05**2, gt=0, description="spectral density of the white velocity on q [m^2/s]"
    )
    bias_noise: float = Field(
        0.01**2, gt=0, description="spectral density of the random walk of b [m^2/s^3]"
    )
    turn_rate_noise: float = Field(
        5e-5, ge=0,
        description="spectral density of the error of the turn-rate input omega "
        "[rad^2/s]: adds turn_rate_noise (J q)(J q)' to the position noise, J q = (qy, -qx); "
        "5e-5 for the planned path's rate (formation_heading 'path'), about 5e-4 for the "
        "heading filter's",
    )
    bias_max: float = Field(0.3, gt=0, description="the bias is clamped to +-this [m/s]")
    range_sigma: float = Field(0.4, gt=0, description="std of one range [m]")
    prior_position_sigma: float = Field(
        5.0, gt=0, description="prior std of each position axis about the goal [m]"
    )
    prior_bias_sigma: float = Field(0.1, gt=0, description="prior std of each bias axis [m/s]")
    history: float = Field(
        6.0, gt=0, description="states and inputs kept to fuse a range at its midpoint [s]"
    )
    iterations: int = Field(3, ge=1, le=20, description="IEKF steps of an iterated update")
    iterated_first: int = Field(
        4, ge=0, description="the first this many fused ranges use the iterated update"
    )
    reacquire_gap: float = Field(
        10.0, gt=0,
        description="a range fused after this long without one from its leader is a "
        "re-acquisition: iterated update [s]",
    )
    gate_sigmas: float = Field(3.0, gt=0, description="gate half-width in sqrt(S)")
    gate_min_excess: float = Field(
        1.2, ge=0, description="a long range is rejected only beyond this excess too [m]"
    )
    gate_max_excess: float = Field(
        2.5, gt=0,
        description="a range longer than predicted by more than this is rejected whatever "
        "S (the gate does not open with the covariance after losses) [m]",
    )
    inflate_sigmas: float = Field(
        1.0, gt=0,
        description="a range fused by inflation has this innovation in sqrt(S) afterwards",
    )
    max_rejections: int = Field(
        3, ge=1, description="after this many rejections in a row from one leader, inflate "
        "and fuse the next long range",
    )
    ungated_first: int = Field(2, ge=0, description="the first this many ranges skip the gate")
    force_agreement: float = Field(
        1.5, gt=0,
        description="a long range is forced (after max_rejections) only if its excess is "
        "within this of the previous long one's [m]: a drift of the estimate repeats, "
        "multipath (2-10 m) does not",
    )
    long_step_max: float = Field(
        0.8, gt=0, allow_inf_nan=True,
        description="a long range inside the gate moves the predicted range by at most this "
        "(its variance raised to that end) [m]; inf = the plain update",
    )

    @model_validator(mode="after")
    def _inflation_inside_gate(self) -> JointConfig:
        if self.inflate_sigmas > self.gate_sigmas:
            raise ValueError("inflate_sigmas must not exceed gate_sigmas (inflation would shrink)")
        if self.gate_max_excess < self.gate_min_excess:
            raise ValueError("gate_max_excess must not be below gate_min_excess")
        return self


@dataclass(frozen=True)
class JointInputs:
    """Inputs of the process model, held from the time they are given until the next."""

    surge: float  # follower's surge speed u [m/s]
    heading: float  # follower's heading psi [rad, NED]
    psi_f: float  # formation heading [rad, NED]
    omega: float  # formation turn rate [rad/s, clockwise positive]


@dataclass(frozen=True)
class RangeDecision:
    """What the filter did with one range: ``kind`` is ``ungated`` (one of the first),
    ``gated`` (inside the gate), ``bounded`` (inside the gate, long, its step held to
    ``long_step_max``), ``short`` (too short: inflated and fused), ``forced`` (too long
    after ``max_rejections`` rejections: inflated and fused) or ``rejected``."""

    accepted: bool
    kind: str
    innovation: float  # z - predicted range [m], before the update
    s: float  # innovation variance before any inflation [m^2]
    iterated: bool  # fused with more than one IEKF step


@dataclass
class JointStats:
    fused: int = 0
    rejected: int = 0
    inflated: int = 0
    bounded: int = 0  # long ranges inside the gate whose step was held to long_step_max
    too_old: int = 0  # ranges older than the history, fused at its oldest state


@dataclass
class _Entry:
    t: float  # [s]
    x: np.ndarray  # (4, 1)
    P: np.ndarray  # (4, 4)
    inputs: JointInputs  # held from t to the next entry


def _sinc(a: float) -> float:
    return math.sin(a) / a if a != 0.0 else 1.0


def transition(inputs: JointInputs, v_f: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold step of the process model over ``dt`` [s].

    Returns ``F`` (4x4) and the input increment ``G`` (4x1): ``x(t + dt) = F x(t) + G``.
    With ``E(s) = [[cos ws, sin ws], [-sin ws, cos ws]]`` (w = omega) and ``W = int_0^dt E``:
    ``F = [[E(dt), dt E(dt)], [0, E(dt)]]`` (q and b turn alike, so b(s) = E(s) b and its
    integral is s E(s) b), ``G = [W g; 0]``, ``g = (u cos(psi - psi_f) - v_f,
    u sin(psi - psi_f))``. For omega = 0: ``F = [[I, dt I], [0, I]]``, ``G = [dt g; 0]``.
    """
    a = inputs.omega * dt
    c, s = math.cos(a), math.sin(a)
    w_diag = dt * _sinc(a)  # sin(a) / omega
    w_off = dt * 0.5 * a * _sinc(0.5 * a) ** 2  # (1 - cos a) / omega
    rel = inputs.heading - inputs.psi_f
    gx = inputs.surge * math.cos(rel) - v_f
    gy = inputs.surge * math.sin(rel)
    F = np.array([
        [c, s, dt * c, dt * s],
        [-s, c, -dt * s, dt * c],
        [0.0, 0.0, c, s],
        [0.0, 0.0, -s, c],
    ])
    G = np.array([[w_diag * gx + w_off * gy], [-w_off * gx + w_diag * gy], [0.0], [0.0]])
    return F, G


def process_noise(cfg: JointConfig, dt: float, q: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Discrete ``Q`` (4x4) over ``dt`` [s] at position ``q`` [m]: per axis ``[[qp dt + qb
    dt^3/3, qb dt^2/2], [qb dt^2/2, qb dt]]`` (qp = position_noise, qb = bias_noise), plus
    ``qw dt (J q)(J q)'`` on the position block (qw = turn_rate_noise, J q = (qy, -qx))."""
    qp, qb, qw = cfg.position_noise, cfg.bias_noise, cfg.turn_rate_noise
    pos = qp * dt + qb * dt**3 / 3.0
    cross = qb * dt**2 / 2.0
    bias = qb * dt
    jx, jy = q[1], -q[0]
    w = qw * dt
    return np.array([
        [pos + w * jx * jx, w * jx * jy, cross, 0.0],
        [w * jx * jy, pos + w * jy * jy, 0.0, cross],
        [cross, 0.0, bias, 0.0],
        [0.0, cross, 0.0, bias],
    ])


def range_and_jacobian(
    x: np.ndarray, p: tuple[float, float], dz: float = 0.0
) -> tuple[float, np.ndarray]:
    """Predicted slant range ``r = sqrt(|q - p|^2 + dz^2)`` [m] from state ``x`` to anchor
    ``p`` with the vertical offset ``dz`` [m] (``|q - p|`` computed in 2-D when ``dz == 0``)
    and its Jacobian ``H = [(qx - px)/r, (qy - py)/r, 0, 0]`` (1x4): 0 under the leader."""
    dx = float(x[0, 0]) - p[0]
    dy = float(x[1, 0]) - p[1]
    r = math.hypot(dx, dy) if dz == 0.0 else math.hypot(dx, dy, dz)
    if r < 1e-9:  # on the leader: any direction, the range is 0
        return 0.0, np.array([[1.0, 0.0, 0.0, 0.0]])
    return r, np.array([[dx / r, dy / r, 0.0, 0.0]])


@dataclass
class _LeaderState:
    anchor: tuple[float, float]  # position in the formation frame [m]
    t_fused: float | None = None  # midpoint time of its last fused range [s]
    rejections: int = 0  # rejected (or fused with a bounded step) in a row
    y_long: float = math.nan  # innovation of the last of those [m]
    stats: JointStats = field(default_factory=JointStats)


class JointRangeFilter:
    """EKF on (qx, qy, bx, by) in the formation frame; see the module docstring.

    Use: :meth:`start` once (prior at the goal), :meth:`step` at every control tick with
    the inputs of that tick, :meth:`update` with each range at its exchange midpoint.
    :meth:`ranges` gives the predicted ranges to both leaders at any time from the head.
    """

    def __init__(self, cfg: JointConfig, d: float, v_f: float, leaders: Sequence[int] = (2, 3),
                 goal: tuple[float, float] | None = None):
        """``goal``: the follower's slot (x, y) [m, formation frame] for side ``d``, its
        prior without a robust start; None: the paper's apex ``(-sqrt(3)/2 d, 0)``."""
        from filterpy.kalman import KalmanFilter

        if d <= 0:
            raise ValueError("formation side d must be positive")
        if len(leaders) < 2:
            raise ValueError("the joint estimator needs two leaders (port, starboard)")
        self.cfg = cfg
        self.d = d
        self.v_f = v_f
        self.slot_goal = goal
        self.leaders = tuple(leaders[:2])
        self._leader = {
            self.leaders[0]: _LeaderState((0.0, -0.5 * d)),
            self.leaders[1]: _LeaderState((0.0, 0.5 * d)),
        }
        self._kf = KalmanFilter(dim_x=4, dim_z=1)
        self._R = np.array([[cfg.range_sigma**2]])
        self._B = np.eye(4)
        self._hist: list[_Entry] = []
        self.stats = JointStats()
        self.last_decision: RangeDecision | None = None
        self._ungated = cfg.ungated_first  # the first this many fused ranges skip the gate
        self._seeded = False  # started at a robust fit's position

    def set_config(self, cfg: JointConfig) -> None:
        """Tuning from now on (a parameter set): noises, gate; the state is kept."""
        self.cfg = cfg
        self._R = np.array([[cfg.range_sigma**2]])

    def set_side(self, d: float) -> None:
        """A new formation side ``d`` [m] (a ground station's command): the leaders' anchors
        at (0, -+d/2) and the goal move (a slot's scales with d); the state, relative to
        their midpoint, is kept."""
        if d <= 0:
            raise ValueError("formation side d must be positive")
        if self.slot_goal is not None:
            k = d / self.d
            self.slot_goal = (self.slot_goal[0] * k, self.slot_goal[1] * k)
        self.d = d
        for leader, y in zip(self.leaders, (-0.5 * d, 0.5 * d), strict=True):
            self._leader[leader].anchor = (0.0, y)

    # -- life cycle -----------------------------------------------------------------------
    @property
    def started(self) -> bool:
        return bool(self._hist)

    @property
    def ready(self) -> bool:
        """Started at a robust fit, or started and a range fused: the prior (the goal) and
        dead reckoning give both ranges from then on, even before the other leader is
        heard."""
        return self.started and (self._seeded or self.stats.fused > 0)

    @property
    def goal(self) -> tuple[float, float]:
        """The follower's goal in the formation frame [m]: its slot, or the apex."""
        return (-SQRT3_2 * self.d, 0.0) if self.slot_goal is None else self.slot_goal

    def start(
        self, t: float, inputs: JointInputs,
        position: tuple[float, float] | None = None, cov: np.ndarray | None = None,
        heard: dict[int, float] | None = None,
    ) -> None:
        """Prior at time ``t`` [s]: the goal (behind the leaders, not its mirror in front),
        ``prior_position_sigma`` per axis; or ``position`` [m] with covariance ``cov``
        (2x2 [m^2]) from a robust start (:mod:`medusa_onboard.estimation.start_fit`), whose
        ranges were checked already: then no range skips the gate, and ``heard`` gives
        the time [s] of each leader's last range in it (:meth:`t_fused`). Zero bias with
        ``prior_bias_sigma``."""
        cfg = self.cfg
        q = self.goal if position is None else position
        x = np.array([[q[0]], [q[1]], [0.0], [0.0]])
        P = np.diag([cfg.prior_position_sigma**2] * 2 + [cfg.prior_bias_sigma**2] * 2)
        if cov is not None:
            P[:2, :2] = cov
        self._ungated = cfg.ungated_first if position is None else 0
        self._seeded = position is not None  # ready at once: the fit used the ranges
        for leader, t_heard in (heard or {}).items():
            self._leader[leader].t_fused = t_heard
        self._hist = [_Entry(t, x, P, inputs)]

    @property
    def t(self) -> float:
        """Time of the head state [s]."""
        return self._hist[-1].t

    def step(self, t: float, inputs: JointInputs) -> None:
        """Propagate the head to ``t`` [s] with the inputs held since the last call, then hold
        ``inputs`` from ``t`` on. ValueError for a time before the head."""
        head = self._hist[-1]
        dt = t - head.t
        if dt < 0.0:
            raise ValueError(f"step to t={t:.3f} s is before the head ({head.t:.3f} s)")
        if dt == 0.0:
            head.inputs = inputs
            return
        x, P = self._propagate(head.x, head.P, head.inputs, dt)
        self._hist.append(_Entry(t, x, P, inputs))
        self._prune()

    def _prune(self) -> None:
        """Keep the entries of the last ``history`` s and the one just before them."""
        cutoff = self._hist[-1].t - self.cfg.history
        n = 0
        while n + 1 < len(self._hist) and self._hist[n + 1].t <= cutoff:
            n += 1
        if n:
            del self._hist[:n]

    # -- model ----------------------------------------------------------------------------
    def _propagate(
        self, x: np.ndarray, P: np.ndarray, inputs: JointInputs, dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """The prior ``(F x + B G, F P F' + Q)`` over ``dt`` [s]: the numpy operations of
        filterpy's ``KalmanFilter.predict`` (alpha 1), without its prior copies (10 Hz)."""
        F, G = transition(inputs, self.v_f, dt)
        Q = process_noise(self.cfg, dt, (float(x[0, 0]), float(x[1, 0])))
        return np.dot(F, x) + np.dot(self._B, G), np.dot(np.dot(F, P), F.T) + Q

    # -- measurements ---------------------------------------------------------------------
    def update(
        self, leader: int, t: float, z: float, dz: float = 0.0, dz_var: float = 0.0
    ) -> RangeDecision:
        """Fuse (or reject) the slant range ``z`` [m] to ``leader`` measured at ``t`` [s]
        (the exchange midpoint), ``dz`` [m] the follower's transducer depth minus the
        leader's and ``dz_var`` [m^2] its variance (0, 0 at the surface): the state at ``t``
        from the history, the gate, the update, then the later states re-propagated. A
        ``t`` after the head extrapolates the head to it with the held inputs; one older
        than the history is fused at its oldest state. ValueError for a ``dz`` or ``dz_var``
        that is not finite or a negative ``dz_var``."""
        if not (math.isfinite(dz) and math.isfinite(dz_var)) or dz_var < 0.0:
            raise ValueError(f"slant range: dz = {dz} m, dz_var = {dz_var} m^2 must be finite "
                             "(dz_var >= 0)")
        if not self.started:
            raise ValueError("start() the filter before fusing ranges")
        ls = self._leader[leader]
        hist = self._hist
        if t < hist[0].t:
            self.stats.too_old += 1
            t = hist[0].t
        j = len(hist) - 1
        while hist[j].t > t:
            j -= 1
        base = hist[j]
        if t > base.t:
            x, P = self._propagate(base.x, base.P, base.inputs, t - base.t)
        else:
            x, P = base.x, base.P
        decision, x, P = self._decide(ls, t, z, x, P, dz, dz_var)
        self.last_decision = decision
        if not decision.accepted:
            return decision
        if t > base.t:
            j += 1
            hist.insert(j, _Entry(t, x, P, base.inputs))
        else:
            base.x, base.P = x, P
        for k in range(j + 1, len(hist)):
            prev, cur = hist[k - 1], hist[k]
            cur.x, cur.P = self._propagate(prev.x, prev.P, prev.inputs, cur.t - prev.t)
        self._prune()
        return decision

    def _decide(
        self, ls: _LeaderState, t: float, z: float, x: np.ndarray, P: np.ndarray,
        dz: float = 0.0, dz_var: float = 0.0,
    ) -> tuple[RangeDecision, np.ndarray, np.ndarray]:
        cfg = self.cfg
        r, H = range_and_jacobian(x, ls.anchor, dz)
        rv = measurement_variance(cfg.range_sigma, r, H, P, dz, dz_var)
        s = float((H @ P @ H.T)[0, 0]) + rv
        y = z - r
        gate = cfg.gate_sigmas * math.sqrt(s)
        iterate = self.stats.fused < cfg.iterated_first or (
            ls.t_fused is None or t - ls.t_fused > cfg.reacquire_gap
        )
        inflate = False
        bounded = math.isfinite(cfg.long_step_max)
        if self.stats.fused < self._ungated:
            kind = "ungated"
        elif ls.rejections < cfg.max_rejections and bounded and cfg.gate_max_excess < y <= gate:
            kind = "gated"  # inside the filter's own gate, beyond the cap: a bounded step
        elif y > min(max(gate, cfg.gate_min_excess), cfg.gate_max_excess):
            agree = abs(y - ls.y_long) <= cfg.force_agreement  # False for nan
            if ls.rejections < cfg.max_rejections or not agree:
                ls.rejections += 1
                ls.y_long = y
                self.stats.rejected += 1
                ls.stats.rejected += 1
                return RangeDecision(False, "rejected", y, s, False), x, P
            kind, inflate = "forced", True
        elif y < -gate:
            kind, inflate = "short", True
        else:
            kind = "gated"
        hph = s - rv
        if inflate:
            P, rv = self._inflated(P, s, y, H, rv, dz)
            iterate = True
            self.stats.inflated += 1
            ls.stats.inflated += 1
        steps = cfg.iterations if iterate else 1
        R = self._R if dz == 0.0 else np.array([[rv]])
        long_run = 0
        confirmed = (ls.rejections >= cfg.max_rejections  # a run of long ones that agree:
                     and abs(y - ls.y_long) <= cfg.force_agreement)  # the state is wrong
        if bounded and kind == "gated" and not confirmed and y * hph / s > cfg.long_step_max:
            # the range-space step hph y / (hph + R) held to long_step_max
            R = np.array([[hph * (y / cfg.long_step_max - 1.0)]])
            kind = "bounded"
            self.stats.bounded += 1
            ls.stats.bounded += 1
            long_run = ls.rejections + 1  # counts with the rejections toward "forced"
            ls.y_long = y
        x, P = self._fuse(x, P, ls.anchor, z, steps, R, dz)
        ls.rejections = long_run
        ls.t_fused = t if ls.t_fused is None else max(ls.t_fused, t)
        self.stats.fused += 1
        ls.stats.fused += 1
        return RangeDecision(True, kind, y, s, steps > 1), x, P

    def _inflated(
        self, P: np.ndarray, s: float, y: float, H: np.ndarray, rv: float, dz: float
    ) -> tuple[np.ndarray, float]:
        """``P`` and the range variance ``rv`` [m^2] raised so that the innovation variance
        becomes ``(y / inflate_sigmas)^2``: ``beta`` added to both position variances grows
        ``S`` by ``beta |H_q|^2`` (``|H_q| = h / r``, exactly 1 at the surface, where all of
        it goes on ``P``). ``beta`` is at most the target itself (what the surface would
        add): near the vertical a horizontal move hardly changes the range, and the rest of
        the excess goes on ``rv`` rather than metres of invented position variance."""
        target = (y / self.cfg.inflate_sigmas) ** 2
        excess = target - s
        if excess <= 0.0:
            return P, rv
        if dz == 0.0:
            hq2, beta = 1.0, excess
        else:
            hq2 = float(H[0, 0] ** 2 + H[0, 1] ** 2)
            beta = min(excess / hq2, target) if hq2 > 0.0 else 0.0
        P = P.copy()
        P[0, 0] += beta
        P[1, 1] += beta
        return P, rv + max(excess - beta * hq2, 0.0)

    def _fuse(
        self, x0: np.ndarray, P0: np.ndarray, anchor: tuple[float, float], z: float, n: int,
        R: np.ndarray, dz: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(Iterated) EKF update of the slant range ``z`` [m] (offset ``dz`` [m]), Joseph
        form (filterpy). Each step linearises at the last iterate ``xi`` and updates the
        prior with the pseudo-measurement ``z - h(xi) + H xi``, so the innovation is
        ``z - h(xi) - H (x0 - xi)``; ``n = 1`` is the plain EKF. The bias is clamped to
        ``+-bias_max``."""
        kf = self._kf
        xi = x0
        for _ in range(n):
            h, H = range_and_jacobian(xi, anchor, dz)
            kf.x, kf.P = x0, P0
            kf.update(np.array([[z - h + float((H @ xi)[0, 0])]]), R=R, H=H)
            xi = kf.x
        x = kf.x.copy()
        np.clip(x[2:], -self.cfg.bias_max, self.cfg.bias_max, out=x[2:])
        return x, kf.P

    # -- outputs --------------------------------------------------------------------------
    def _entry_at(self, t: float) -> _Entry:
        hist = self._hist
        j = len(hist) - 1
        while j > 0 and hist[j].t > t:
            j -= 1
        return hist[j]

    def state(self, t: float) -> np.ndarray:
        """State (qx, qy, bx, by) [m, m/s] at ``t`` [s], extrapolated from the latest stored
        state at or before ``t`` with its held inputs (no covariance); nan before start."""
        if not self.started:
            return np.full(4, math.nan)
        e = self._entry_at(t)
        dt = t - e.t
        if dt <= 0.0:
            return e.x[:, 0].copy()
        F, G = transition(e.inputs, self.v_f, dt)
        return (F @ e.x + G)[:, 0]

    def ranges(self, t: float) -> tuple[float, float]:
        """Predicted ranges [m] to ``leaders[0]`` (port) and ``leaders[1]`` (starboard) at
        ``t`` [s]; nan before start."""
        x = self.state(t)
        out = []
        for leader in self.leaders:
            px, py = self._leader[leader].anchor
            out.append(math.hypot(x[0] - px, x[1] - py))
        return out[0], out[1]

    def t_fused(self, leader: int) -> float | None:
        """Midpoint time [s] of the last range of ``leader`` that was fused, or None."""
        return self._leader[leader].t_fused

    def rejecting(self, leader: int) -> bool:
        """True while the last ranges of ``leader`` were long: rejected by the gate, or
        fused with a bounded step."""
        return self._leader[leader].rejections > 0

    def leader_stats(self, leader: int) -> JointStats:
        return self._leader[leader].stats

    def covariance(self) -> np.ndarray:
        """Covariance of the head state (4x4) [m^2, m^2/s, m^2/s^2]."""
        return self._hist[-1].P.copy() if self.started else np.full((4, 4), math.nan)

    def position_covariance(self) -> tuple[float, float, float] | None:
        """(sxx, sxy, syy) [m^2]: the head state's position covariance P[:2, :2] in the
        formation frame; None before start."""
        if not self.started:
            return None
        P = self._hist[-1].P
        return float(P[0, 0]), float(P[0, 1]), float(P[1, 1])

    def position_sigma(self) -> float:
        """Consistency figure: std [m] of the head position along its worst axis (square
        root of the largest eigenvalue of the position covariance); inf before start."""
        if not self.started:
            return math.inf
        P = self._hist[-1].P
        a, b, c = float(P[0, 0]), float(P[0, 1]), float(P[1, 1])
        lam = 0.5 * (a + c) + math.hypot(0.5 * (a - c), b)
        return math.sqrt(max(lam, 0.0))
