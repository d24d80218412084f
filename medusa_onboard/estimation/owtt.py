"""OWTT estimator: the follower's position and its clock, from one-way pseudo-ranges.

Frame: the formation frame of :mod:`medusa_onboard.estimation.joint` (origin the leaders'
midpoint, x along the formation heading, y to starboard; port leader ``leaders[0]`` at
``(0, -d/2)``, starboard ``leaders[1]`` at ``(0, +d/2)``), metres.

State ``x = (qx, qy, beta, beta_dot)``: the position ``q`` [m], the follower's clock offset
``beta = c * offset`` [m] (its clock minus GNSS time, ``offset`` [s], times the sound speed
``c``) and its drift ``beta_dot = c * drift`` [m/s] (``drift`` [s/s]; 1 ppm is 1.5 mm/s).
The clock is carried in metres so that the covariance is well conditioned (a chip-scale
atomic clock's 1e-10 s/s would otherwise sit 20 orders of magnitude below the position's
variance); :attr:`OwttFilter.offset` and :attr:`~OwttFilter.drift` give it in seconds.

Process (time ``t`` [s] is an argument; ``v`` the follower's velocity in the frame,
relative to the midpoint, from its own motion model, [m/s]): ``q' = v + w_q`` (white
velocity, ``q_pos`` [m^2/s] per axis: the own-motion error), ``beta' = beta_dot + w_b``
(white frequency noise ``q_offset`` [m^2/s]), ``beta_dot' = w_d`` (random-walk drift,
``q_drift`` [m^2/s^3]). Integrated exactly over each step (the clock's ``Q`` is the
usual two-state one: ``[[q_b dt + q_d dt^3/3, q_d dt^2/2], [q_d dt^2/2, q_d dt]]``).

Measurements (slant ranges with ``dz`` the known vertical offset [m], 0 at the surface):

* one-way pseudo-range from leader i: ``rho = sqrt(|q - p_i|^2 + dz^2) + beta``,
  ``H = [(q - p_i)'/r, 1, 0]`` (:meth:`OwttFilter.update_one_way`);
* two-way range: the same without ``beta``, ``H = [(q - p_i)'/r, 0, 0]`` (clock-free,
  :meth:`OwttFilter.update_two_way`).

What can be told apart: ``rho_3 - rho_2 = r_3 - r_2``, so the differential mode is
clock-free; the common mode ``(r_2 + r_3)/2`` and ``beta`` enter the one-way ranges the
same way, and while the follower holds its slot (the gradients' sum fixed) only the prior
on the clock, its drift model, or a two-way range separates them: either the clock is good
enough (a chip-scale atomic clock, 1e-4 ppm: 0.27 mm in 30 min) or an occasional two-way
exchange calibrates it (benchmarks/owtt_feasibility.py). Updates are Joseph-form EKF
updates; an innovation beyond ``gate`` sqrt(S) is rejected and counted, and after
``reacquire_after`` rejections in a row of one leader's ranges the position's covariance
is reset to its prior (a filter started far off, e.g. 13 m beside its slot, otherwise
stays locked out of that leader's ranges while the other's hold it wrong). The
filter is started near the truth (the slot, or a batch fit as the joint estimator's
robust start): from the wrong side of the baseline it converges to the mirror.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from pydantic import Field

from medusa_onboard.common.config import Model


class OwttFilterConfig(Model):
    sound_speed: float = Field(1500.0, ge=1400, le=1600, description="[m/s]")
    q_pos: float = Field(0.0025, ge=0, description="own-motion error, white velocity "
                         "[m^2/s] per axis")
    q_offset: float = Field(1e-6, ge=0, description="clock offset white noise, c^2 "
                            "included [m^2/s]")
    q_drift: float = Field(1e-12, ge=0, description="clock drift random walk, c^2 included "
                           "[m^2/s^3]")
    pos_sigma0: float = Field(5.0, gt=0, description="prior position sigma per axis [m]")
    offset_sigma0: float = Field(1e-5, gt=0, description="clock offset prior sigma: set "
                                 "at the surface [s]")
    drift_ppm: float = Field(1.0, gt=0, description="the clock's drift, prior sigma [ppm]")
    one_way_sigma: float = Field(0.28, gt=0, description="pseudo-range sigma [m]")
    two_way_sigma: float = Field(0.2, gt=0, description="two-way range sigma [m]")
    gate: float = Field(5.0, gt=0, description="innovations beyond gate sqrt(S) are "
                        "rejected")
    reacquire_after: int = Field(10, ge=1, description="after this many rejections in a "
                                 "row from one leader the position's covariance is reset "
                                 "to its prior")


class OwttFilter:
    """EKF of ``(qx, qy, c offset, c drift)``; every method takes the time [s]."""

    def __init__(self, cfg: OwttFilterConfig, d: float, q0: tuple[float, float], t0: float,
                 leaders: Sequence[int] = (2, 3)) -> None:
        if d <= 0:
            raise ValueError("formation side d must be positive")
        if len(leaders) != 2 or leaders[0] == leaders[1]:
            raise ValueError(f"leaders {tuple(leaders)}: two distinct ids, port first")
        self.cfg = cfg
        c = cfg.sound_speed
        self.p = {leaders[0]: np.array([0.0, -0.5 * d]), leaders[1]: np.array([0.0, 0.5 * d])}
        self.x = np.array([q0[0], q0[1], 0.0, 0.0])
        self.P = np.diag([cfg.pos_sigma0 ** 2, cfg.pos_sigma0 ** 2,
                          (c * cfg.offset_sigma0) ** 2, (c * cfg.drift_ppm * 1e-6) ** 2])
        self.t = t0
        self.rejected = 0
        self.fused = 0
        self.reacquisitions = 0
        self._in_a_row = dict.fromkeys(self.p, 0)  # rejections in a row, per leader

    def _reacquire(self) -> None:
        """The position's covariance back to its prior (correlations with the clock
        dropped): a state the gate has locked out of its measurements listens again."""
        s2 = self.cfg.pos_sigma0 ** 2
        self.P[:2, :] = 0.0
        self.P[:, :2] = 0.0
        self.P[0, 0] = self.P[1, 1] = s2
        self.reacquisitions += 1
        self._in_a_row = dict.fromkeys(self.p, 0)

    @property
    def position(self) -> tuple[float, float]:
        return float(self.x[0]), float(self.x[1])

    @property
    def offset(self) -> float:
        """The clock offset estimate [s] (follower minus GNSS)."""
        return float(self.x[2]) / self.cfg.sound_speed

    @property
    def drift(self) -> float:
        """The clock drift estimate [s/s]."""
        return float(self.x[3]) / self.cfg.sound_speed

    def ranges(self) -> tuple[float, float]:
        """Horizontal ranges [m] to the port and starboard leaders at the estimate."""
        q = self.x[:2]
        a, b = self.p.values()
        return float(np.hypot(*(q - a))), float(np.hypot(*(q - b)))

    def predict(self, t: float, v: tuple[float, float] = (0.0, 0.0)) -> None:
        """Propagate to ``t`` [s] with the relative velocity ``v`` [m/s] held."""
        dt = t - self.t
        if dt < 0:
            raise ValueError(f"predict to t = {t} before the filter's time {self.t}")
        if dt == 0:
            return
        cfg = self.cfg
        F = np.eye(4)
        F[2, 3] = dt
        qd, qb = cfg.q_drift, cfg.q_offset
        Q = np.zeros((4, 4))
        Q[0, 0] = Q[1, 1] = cfg.q_pos * dt
        Q[2:, 2:] = [[qb * dt + qd * dt ** 3 / 3, qd * dt ** 2 / 2], [qd * dt ** 2 / 2, qd * dt]]
        self.x = F @ self.x
        self.x[0] += v[0] * dt
        self.x[1] += v[1] * dt
        self.P = F @ self.P @ F.T + Q
        self.t = t

    def update_one_way(self, leader: int, t: float, rho: float, dz: float = 0.0,
                       sigma: float | None = None) -> bool:
        """Fuse a pseudo-range ``rho`` [m] received at ``t``; False if gated out."""
        s = self.cfg.one_way_sigma if sigma is None else sigma
        return self._update(leader, t, rho, dz, s, clock=True)

    def update_two_way(self, leader: int, t: float, r: float, dz: float = 0.0,
                       sigma: float | None = None) -> bool:
        """Fuse a two-way range ``r`` [m] dated ``t`` (the exchange's midpoint)."""
        s = self.cfg.two_way_sigma if sigma is None else sigma
        return self._update(leader, t, r, dz, s, clock=False)

    def _update(self, leader: int, t: float, z: float, dz: float, sigma: float,
                clock: bool) -> bool:
        if leader not in self.p:
            raise ValueError(f"leader {leader} is not one of {tuple(self.p)}")
        self.predict(t)
        diff = self.x[:2] - self.p[leader]
        r = math.sqrt(float(diff @ diff) + dz * dz)
        H = np.zeros(4)
        if r > 0:
            H[:2] = diff / r
        H[2] = 1.0 if clock else 0.0
        nu = z - (r + (self.x[2] if clock else 0.0))
        PH = self.P @ H
        S = float(H @ PH) + sigma * sigma
        if abs(nu) > self.cfg.gate * math.sqrt(S):
            self.rejected += 1
            self._in_a_row[leader] += 1
            if self._in_a_row[leader] >= self.cfg.reacquire_after:
                self._reacquire()
            return False
        self._in_a_row[leader] = 0
        K = PH / S
        self.x = self.x + K * nu
        A = np.eye(4) - np.outer(K, H)
        self.P = A @ self.P @ A.T + np.outer(K, K) * sigma * sigma
        self.fused += 1
        return True
