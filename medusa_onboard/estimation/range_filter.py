"""Hybrid Kalman filters: continuous-time prediction, discrete acoustic updates.

The paper (III-B) turns the 4 s acoustic ranges into a continuous signal with a filter on
the constant-velocity model ``zeta1' = zeta2, zeta2' = w, z_k = zeta1_k + n_k``: between
measurements the estimate is the prediction, which is what gives the sawtooth of Fig. 10.
The state is kept at the time of the last update; :meth:`HybridCVFilter.estimate` predicts
it forward without changing it, so queries at 10 Hz cost a multiplication and the filter
never depends on how often it is asked.

filterpy (which imports scipy, about 1 s) is imported where the first filter is built, so
reading a configuration (``CVFilterConfig``) does not pay for it.

The same filter serves for ranges [m] and, with the innovation wrapped, for headings [rad].
Under water the follower gives it each slant range projected to the horizontal
(:func:`~medusa_onboard.estimation.slant.horizontal`) with that projection's sigma
(:func:`~medusa_onboard.estimation.slant.horizontal_sigma`, amplified by r / h) as the
measurement's; without a sigma an update uses ``measurement_sigma``, as in the paper.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.common.config import Model


class CVFilterConfig(Model):
    """Tuning of one constant-velocity hybrid filter (units of the filtered quantity q)."""

    process_noise: float = Field(
        0.02, gt=0, description="spectral density of the white acceleration w [q^2/s^3]"
    )
    measurement_sigma: float = Field(0.3, gt=0, description="std of one measurement [q]")
    initial_rate_sigma: float = Field(0.5, gt=0, description="std of the first rate guess [q/s]")
    rate_horizon: float = Field(
        math.inf, gt=0,
        description="extrapolate with the rate for at most this long after an update [s]; "
        "inf = the plain hybrid filter (the paper)",
    )


def cv_process_noise(dt: float, spectral_density: float) -> np.ndarray:
    """Process noise [q^2, q^2/s; q^2/s, q^2/s^2] of the constant-velocity model over ``dt``
    [s] for white acceleration of ``spectral_density`` [q^2/s^3]::

        Q = q [[dt^3 / 3, dt^2 / 2], [dt^2 / 2, dt]]

    The very numbers of filterpy's ``Q_continuous_white_noise(dim=2, ...)`` (a test holds
    them equal bit for bit) without its block-diagonal assembly, which cost as much as
    the rest of an update.
    """
    return np.array([[(dt**3) / 3.0, (dt**2) / 2.0], [(dt**2) / 2.0, dt]]) * spectral_density


class HybridCVFilter:
    """Constant-velocity hybrid Kalman filter on a scalar quantity.

    ``angular=True`` treats the quantity as an angle: innovations and outputs are wrapped
    to [-pi, pi).
    """

    def __init__(self, cfg: CVFilterConfig, angular: bool = False) -> None:
        from filterpy.kalman import KalmanFilter

        self.cfg = cfg
        self.angular = angular
        self._kf = KalmanFilter(dim_x=2, dim_z=1)
        self._kf.H = np.array([[1.0, 0.0]])
        self._kf.R = np.array([[cfg.measurement_sigma**2]])
        self.t_last: float | None = None
        self.updates = 0
        # plain-float copy of the state for cheap extrapolation
        self._q = 0.0
        self._rate = 0.0

    @property
    def initialized(self) -> bool:
        return self.t_last is not None

    def update(self, t: float, z: float, sigma: float | None = None) -> float:
        """Fuse measurement ``z`` taken at time ``t`` [s] with std ``sigma`` [q] (None:
        ``measurement_sigma``); return the innovation.

        Updates must come in time order; an older one than the state is refused with
        ``ValueError`` (the caller decides what to do with it), as is a ``sigma`` that is
        not finite and positive.
        """
        if sigma is not None and not (math.isfinite(sigma) and sigma > 0.0):
            raise ValueError(f"measurement sigma {sigma} must be finite and positive")
        kf = self._kf
        if self.t_last is None:
            s = self.cfg.measurement_sigma if sigma is None else sigma
            kf.x = np.array([[z], [0.0]])
            kf.P = np.diag([s**2, self.cfg.initial_rate_sigma**2])
            self.t_last = t
            self._store()
            self.updates = 1
            return 0.0
        dt = t - self.t_last
        if dt < 0.0:
            raise ValueError(
                f"measurement at t={t:.3f} s is older than the state ({self.t_last:.3f} s)"
            )
        if dt > 0.0:
            kf.F = np.array([[1.0, dt], [0.0, 1.0]])
            kf.Q = cv_process_noise(dt, self.cfg.process_noise)
            kf.predict()
        if self.angular:
            # pre-wrap the measurement next to the prediction: wraps the innovation
            z = float(kf.x[0, 0]) + wrap_pi(z - float(kf.x[0, 0]))
        innovation = z - float(kf.x[0, 0])
        if sigma is None:
            kf.update(z)
        else:
            kf.update(z, R=sigma**2)
        if self.angular:
            kf.x[0, 0] = wrap_pi(float(kf.x[0, 0]))
        self.t_last = t
        self.updates += 1
        self._store()
        return innovation

    def _store(self) -> None:
        self._q = float(self._kf.x[0, 0])
        self._rate = float(self._kf.x[1, 0])

    def estimate(self, t: float) -> tuple[float, float]:
        """Continuous estimate (value, rate) at time ``t``; (nan, nan) before the first update."""
        if self.t_last is None:
            return math.nan, math.nan
        q = self._q + self._rate * min(t - self.t_last, self.cfg.rate_horizon)
        return (wrap_pi(q) if self.angular else q), self._rate

    def std(self, t: float) -> float:
        """Predicted standard deviation of the value at ``t`` (P propagated, not stored)."""
        if self.t_last is None:
            return math.inf
        dt = t - self.t_last
        p = self._kf.P
        q = self.cfg.process_noise
        var = p[0, 0] + 2 * dt * p[0, 1] + dt * dt * p[1, 1] + q * dt**3 / 3.0
        return math.sqrt(max(var, 0.0))
