"""A robust start for the joint estimator: an outlier-robust batch fit of the first ranges.

Why a batch fit and not a filter that carries both mirror hypotheses: a Kalman filter is
started from *one* range at a time and has to trust it (the first range has nothing to be
gated against), so one multipath range at the start puts it metres off, after which its
gate rejects the true ranges. A batch over the first ranges of both leaders sees them all
at once: it can score every candidate position against every range, with a cost that a
few outliers cannot dominate, and it can say *how much* better the best position is than
the best one on the other side of the leaders' baseline (the mirror, which ranges alone
cannot exclude). A two-hypothesis filter would need the same robust scoring of each
hypothesis, and still could not reject an outlier fused at its start. The batch costs one
small grid search per range (every 2 s), nothing per tick but a 2x2 affine step.

Frame: the formation frame of :mod:`medusa_onboard.estimation.joint` (origin at the
leaders' midpoint, x along the formation heading, y to starboard, metres); the port
leader at ``(0, -d/2)``, the starboard one at ``(0, +d/2)``.

Model: the follower's position ``q(t) = A(t) q0 + c(t)``, with ``q0`` its position at the
first range and ``A``, ``c`` the dead reckoning of the joint estimator's process model
(:func:`~medusa_onboard.estimation.joint.transition`) with zero velocity bias: its own
surge and heading, the formation heading and turn rate and the planned formation speed.
A range ``z`` to leader ``p`` at ``t`` predicts ``|A(t) q0 + c(t) - p|``, or under water the
slant range ``sqrt(|A(t) q0 + c(t) - p|^2 + dz^2)`` with that range's vertical offset ``dz``
(the follower's transducer depth minus the leader's, [m], positive down; the 2-D distance
when ``dz == 0``, as at the surface): the position stays horizontal, and the residuals,
the truncation and the inliers are in slant-range units. Near the vertical a range says
little about the horizontal position; the covariance below shows it (its Jacobian rows are
``(q - p)' / r``, short there). The unknown is
``q0`` (2 numbers); the bias is left out: over the ``window`` (40 s) a current of 0.1 m/s
moves the dead reckoning by 4 m at most, which ``sigma`` and the truncation absorb.

Cost (a truncated quadratic, robust, one-sided as multipath is):
``J(q0) = sum_k min(e_k^2 / sigma^2, c_k^2)``, ``e_k`` the residual (measured minus
predicted) of range ``k``, ``c_k = trunc`` for a long range and ``trunc_short`` for a short
one: an outlier costs at most ``trunc^2`` whatever its size, so it cannot pull the fit, and
a candidate that makes true ranges look too short pays more than one that makes them look
long. Minimised on a 1 m grid over a square that holds every position
the ranges allow (half side: the longest range + the baseline), then on a 0.1 m grid about
the best cell on *each side* of the baseline (the side of the latest position, ``A q + c``).
The inliers are the ranges with ``|e| <= trunc sigma`` at the best.

Consistency (what :attr:`StartFit.consistent` means, and what the follower waits for before
it trusts the estimate): at least ``min_per_leader`` inliers from each leader, inliers at
least ``min_inlier_fraction`` of the ranges, and the mirror side excluded: its best cost
``mirror_margin`` above the best one's, or its best within ``mirror_merge`` m of the best (the
two hypotheses are then the same place, near the baseline, and either will do).

No I/O, no clock: time is an argument.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import Field

from medusa_onboard.common.config import Model
from medusa_onboard.estimation.joint import JointInputs, transition
from medusa_onboard.estimation.slant import horizontal


class StartConfig(Model):
    """Tuning of the robust start (:class:`StartFit`) and of the follower's motion before
    the fit is consistent (:func:`medusa_onboard.estimation.start_motion.start_velocity`)."""

    enabled: bool = Field(
        True, description="estimator 'joint' starts from this fit (false: from the goal at "
        "the first range, ungated, as before)",
    )
    sigma: float = Field(
        0.6, gt=0, description="std of a range residual in the fit [m]: range noise and "
        "the dead reckoning's drift over the window",
    )
    trunc: float = Field(
        3.0, gt=0, description="a range longer than predicted by more than trunc sigma "
        "costs trunc^2 (multipath)",
    )
    trunc_short: float = Field(
        6.0, gt=0, description="one shorter by more than trunc_short sigma costs "
        "trunc_short^2 (multipath cannot shorten a range: a short one counts against the "
        "candidate; bounded so that a gross error cannot rule everything out)",
    )
    window: float = Field(40.0, gt=0, description="ranges of the last this many s are fitted")
    min_per_leader: int = Field(3, ge=2, description="inliers needed from each leader")
    min_inlier_fraction: float = Field(
        0.7, gt=0, le=1, description="inliers needed, as a share of the ranges fitted"
    )
    mirror_margin: float = Field(
        12.0, gt=0, description="the mirror side is excluded when its best cost is this much "
        "above the best (cost in squared sigmas)",
    )
    mirror_merge: float = Field(
        3.0, ge=0, description="or when its best is within this of the best (both near the "
        "baseline, where qx is badly conditioned) [m]",
    )
    handover_behind: float = Field(
        5.0, ge=0, description="the formation law takes over once the consistent estimate "
        "is this far behind the leaders' baseline [m]",
    )
    clearance: float = Field(
        4.0, gt=0, description="the start motion keeps this far from a leader [m]"
    )
    back_speed: float = Field(
        0.2, ge=0, description="before the handover: the largest speed backwards relative "
        "to the formation [m/s]",
    )
    forward_speed: float = Field(
        0.4, ge=0, description="before the handover: the largest speed forwards relative "
        "to the formation [m/s]",
    )
    min_speed: float = Field(
        0.15, ge=0, description="before the fit is consistent it falls back at least this "
        "fast near the goal's distance from the baseline (the motion that resolves the "
        "mirror) [m/s]",
    )
    max_fallback: float = Field(
        3.0, ge=0, description="before the fit is consistent it falls back to at most this "
        "beyond the goal's distance from the baseline [m]",
    )
    along_gain: float = Field(
        0.1, gt=0, description="before the handover: speed along the formation per metre "
        "from the goal's distance to the baseline [1/s]",
    )
    lateral_speed: float = Field(
        0.3, ge=0, description="the start motion's largest speed across the formation [m/s]"
    )
    lateral_gain: float = Field(
        0.1, gt=0, description="the start motion's lateral speed per metre off its lane [1/s]"
    )


@dataclass(frozen=True)
class FitResult:
    """One fit: ``q0`` [m] at the first range and ``q`` [m] at the latest one, both in the
    formation frame; ``cost`` and ``mirror_cost`` [squared sigmas] at the best and at the
    best on the other side of the baseline (inf when that side is empty), ``mirror`` its
    position at the latest range [m]; ``inliers`` per leader; ``n`` ranges fitted;
    ``cov`` the 2x2 covariance of ``q`` [m^2] from the inliers; ``located``: enough
    inliers (the position is known up to its mirror); ``consistent``: located and the
    mirror excluded."""

    q0: tuple[float, float]
    q: tuple[float, float]
    cost: float
    mirror_cost: float
    mirror: tuple[float, float] | None
    inliers: dict[int, int]
    n: int
    cov: np.ndarray
    located: bool
    consistent: bool


@dataclass
class _Range:
    leader: int
    z: float  # slant range [m]
    a: np.ndarray  # (2, 2): q(t) = a q0 + c
    c: np.ndarray  # (2,)
    dz: float = 0.0  # vertical offset follower - leader transducers [m]


def _affine_step(
    a: np.ndarray, c: np.ndarray, inputs: JointInputs, v_f: float, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """The dead reckoning over ``dt`` [s]: ``q' = E q + w`` from :func:`transition`'s
    position block (zero bias)."""
    F, G = transition(inputs, v_f, dt)
    e = F[:2, :2]
    return e @ a, e @ c + G[:2, 0]


class StartFit:
    """Collects ranges and the dead reckoning from the first range on; :meth:`fit` after
    each range. Use: :meth:`step` at every tick (the inputs held from then on),
    :meth:`add` with each range at its exchange midpoint."""

    def __init__(self, cfg: StartConfig, d: float, v_f: float, leaders: tuple[int, int]) -> None:
        if d <= 0:
            raise ValueError("formation side d must be positive")
        self.cfg = cfg
        self.d = d
        self.v_f = v_f
        self.leaders = leaders
        self.anchors = {leaders[0]: (0.0, -0.5 * d), leaders[1]: (0.0, 0.5 * d)}
        self._t: float | None = None  # time of the dead reckoning's head [s]
        self._t0 = math.nan  # time of q0 [s]
        self._inputs: JointInputs | None = None
        self._a = np.eye(2)
        self._c = np.zeros(2)
        self._ranges: list[tuple[float, _Range]] = []  # (t_mid, range)
        self.t_last: dict[int, float] = {}  # midpoint of each leader's last range [s]
        self.result: FitResult | None = None

    @property
    def started(self) -> bool:
        return self._t is not None

    @property
    def consistent(self) -> bool:
        return self.result is not None and self.result.consistent

    def _head_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The affine map at ``t`` [s]: the head's, extrapolated with the held inputs."""
        assert self._t is not None and self._inputs is not None
        if t <= self._t:
            return self._a, self._c
        return _affine_step(self._a, self._c, self._inputs, self.v_f, t - self._t)

    def step(self, t: float, inputs: JointInputs) -> None:
        """Dead reckoning to ``t`` [s] with the inputs held so far, then ``inputs`` held
        (the first call sets the origin of ``q0``'s time)."""
        if self._t is None:
            self._t, self._t0 = t, t
        elif t > self._t:
            self._a, self._c = self._head_at(t)
            self._t = t
        self._inputs = inputs

    def add(self, leader: int, t: float, z: float, dz: float = 0.0) -> FitResult | None:
        """A slant range ``z`` [m] to ``leader`` at ``t`` [s] (a midpoint at most a tick
        old: dated at the head if older) with the vertical offset ``dz`` [m] at that range
        (0 at the surface), then the fit; None while a leader has no range."""
        if not self.started:
            raise ValueError("step() the start fit before adding ranges")
        if leader not in self.anchors:
            raise ValueError(f"leader {leader} is not one of {self.leaders}")
        if not math.isfinite(dz):
            raise ValueError(f"slant range: dz = {dz} m must be finite")
        a, c = self._head_at(t)
        self._ranges.append((t, _Range(leader, z, a.copy(), c.copy(), dz)))
        self.t_last[leader] = max(t, self.t_last.get(leader, t))
        cutoff = t - self.cfg.window
        self._ranges = [(tr, r) for tr, r in self._ranges if tr >= cutoff]
        if not all(any(r.leader == i for _, r in self._ranges) for i in self.leaders):
            return None
        self.result = self.fit(t)
        return self.result

    def position(self, t: float) -> tuple[float, float] | None:
        """The fitted position [m] at ``t`` [s] (the best q0 dead-reckoned), None before a
        fit that is ``located``."""
        if self.result is None or not self.result.located or not self.started:
            return None
        a, c = self._head_at(t)
        q = a @ np.array(self.result.q0) + c
        return float(q[0]), float(q[1])

    def nearest(self, t: float, span: float = 8.0) -> float | None:
        """The shortest horizontal distance [m] of the last ``span`` s before ``t`` [s]
        (two ranging cycles; each slant range projected with its ``dz``,
        :func:`~medusa_onboard.estimation.slant.horizontal`), None if none: multipath only
        lengthens a range, so this bounds the horizontal distance to the nearer leader from
        above, robustly, before there is a fit."""
        recent = [horizontal(r.z, r.dz) for tr, r in self._ranges if tr >= t - span]
        return min(recent) if recent else None

    # -- the fit --------------------------------------------------------------------------
    def _costs(self, qx: np.ndarray, qy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cost [squared sigmas] of each candidate q0 (arrays of one shape) and the
        residuals [m] (one more, leading axis: the ranges)."""
        cfg = self.cfg
        res = []
        for _, r in self._ranges:
            px, py = self.anchors[r.leader]
            x = r.a[0, 0] * qx + r.a[0, 1] * qy + r.c[0] - px
            y = r.a[1, 0] * qx + r.a[1, 1] * qy + r.c[1] - py
            pred = np.hypot(x, y) if r.dz == 0.0 else np.sqrt(x * x + y * y + r.dz * r.dz)
            res.append(r.z - pred)
        e = np.stack(res)
        cap = np.where(e > 0.0, cfg.trunc**2, cfg.trunc_short**2)
        cost = np.minimum((e / cfg.sigma) ** 2, cap).sum(axis=0)
        return cost, e

    def _side(self, qx: np.ndarray, qy: np.ndarray, t: float) -> np.ndarray:
        """True where the candidate is behind the baseline at ``t`` [s]."""
        a, c = self._head_at(t)
        return a[0, 0] * qx + a[0, 1] * qy + c[0] < 0.0

    def _refine(self, x0: float, y0: float, behind: bool, t: float) -> tuple[float, float, float]:
        """Best (qx, qy, cost) on a 0.1 m grid of +-1 m about (x0, y0), on one side."""
        g = np.arange(-1.0, 1.0001, 0.1)
        qx, qy = np.meshgrid(x0 + g, y0 + g)
        cost, _ = self._costs(qx, qy)
        cost = np.where(self._side(qx, qy, t) == behind, cost, np.inf)
        k = int(np.argmin(cost))
        return float(qx.flat[k]), float(qy.flat[k]), float(cost.flat[k])

    def fit(self, t: float) -> FitResult:
        """The robust fit of the ranges held, at the latest range's time ``t`` [s]."""
        cfg = self.cfg
        half = max(r.z for _, r in self._ranges) + self.d
        a, c = self._head_at(t)
        # centre the grid on where q0 must be for q(t) to lie near the leaders
        centre = np.linalg.solve(a, -c) if abs(np.linalg.det(a)) > 1e-9 else np.zeros(2)
        g = np.arange(-half, half + 0.5, 1.0)
        qx, qy = np.meshgrid(centre[0] + g, centre[1] + g)
        cost, _ = self._costs(qx, qy)
        behind = self._side(qx, qy, t)
        best: dict[bool, tuple[float, float, float]] = {}
        for side in (True, False):
            masked = np.where(behind == side, cost, np.inf)
            k = int(np.argmin(masked))
            if math.isfinite(float(masked.flat[k])):
                best[side] = self._refine(float(qx.flat[k]), float(qy.flat[k]), side, t)
        side = min(best, key=lambda s: best[s][2])
        bx, by, bcost = best[side]
        other = best.get(not side)
        _, e = self._costs(np.array(bx), np.array(by))
        inl = np.abs(e) <= cfg.trunc * cfg.sigma
        per = {i: sum(1 for (_, r), ok in zip(self._ranges, inl, strict=True)
                      if ok and r.leader == i) for i in self.leaders}
        q = a @ np.array([bx, by]) + c
        mirror = None
        if other is not None:
            m = a @ np.array(other[:2]) + c
            mirror = (float(m[0]), float(m[1]))
        cov = self._covariance(np.array([bx, by]), inl, a)
        n = len(self._ranges)
        mirror_cost = other[2] if other is not None else math.inf
        located = (all(v >= cfg.min_per_leader for v in per.values())
                   and int(inl.sum()) >= cfg.min_inlier_fraction * n)
        consistent = located and (
            mirror_cost - bcost >= cfg.mirror_margin or mirror is None
            or math.dist(mirror, (float(q[0]), float(q[1]))) <= cfg.mirror_merge)
        return FitResult((bx, by), (float(q[0]), float(q[1])), bcost, mirror_cost, mirror,
                         per, n, cov, located, consistent)

    def _covariance(self, q0: np.ndarray, inliers: np.ndarray, a: np.ndarray) -> np.ndarray:
        """``A (H' H)^-1 A' sigma^2`` on the inliers (H the slant ranges' Jacobians in q0,
        ``(q - p)' A / r``); a large diagonal when they leave a direction unobserved."""
        rows = []
        for (_, r), ok in zip(self._ranges, inliers, strict=True):
            if not ok:
                continue
            v = r.a @ q0 + r.c - np.array(self.anchors[r.leader])
            n = float(np.hypot(v[0], v[1])) if r.dz == 0.0 else math.hypot(v[0], v[1], r.dz)
            if n > 1e-9:
                rows.append((v / n) @ r.a)
        if len(rows) < 2:
            return np.eye(2) * 1e4
        h = np.array(rows)
        info = h.T @ h
        if np.linalg.cond(info) > 1e8:
            return np.eye(2) * 1e4
        p0 = np.linalg.inv(info) * self.cfg.sigma**2
        return a @ p0 @ a.T
