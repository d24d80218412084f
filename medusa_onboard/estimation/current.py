"""Water current seen by a vehicle with GNSS, and the crab angle that holds a course in it.

A leader knows its velocity over ground (GNSS) and through the water (surge ``u`` along its
heading ``psi``; sway is not measured and taken as 0), so the current is their difference,

    c = (p_k - p_{k-1}) / dt - u (cos psi, sin psi)        [m/s, NED],

with the water velocity averaged over the step (trapezoid). :class:`CurrentEstimator`
low-passes it in NED with two first-order stages of time constant ``tau / 2`` each: a
steady current is a constant there, so the estimate does not lag on a turn, where the
crab angle itself changes with the path's tangent. Two stages, because the difference of
two noisy fixes is white noise of ``sqrt(2) sigma_gnss / dt`` (1.4 m/s at 0.1 m and 10 Hz)
and a single first-order stage passes its last sample with the gain ``dt / tau``: about
0.003 m/s of jitter (0.35 deg of crab at 0.5 m/s) at any instant, which a held estimate
would keep for a whole turn; the second stage takes it under 1e-3 m/s. Each stage starts
as the running mean of its input (gain ``dt / elapsed`` while less than ``tau / 2`` of
samples were used), so the estimate neither starts from an arbitrary zero nor weights the
first noisy sample for ``tau`` seconds; it is given out once ``tau / 2`` of samples are
in (before that, a leader sends no crab angle). A step longer
than ``MAX_DT`` (a GNSS gap, a pause) is not used: the water velocity of its end samples
says nothing of what happened in between; the position is taken as the new reference.
A sample given with ``hold`` (the leader is on a turn of its path) only moves that
reference: on a turn the vehicle sideslips, and its sway velocity, which it does not
measure, would read as current (0.01-0.02 m/s on MEDUSA's 30 m turns at 0.5 m/s; through
the low-pass, up to 1.3 deg of crab angle after a turn without any current).

:func:`crab_angle` is the heading minus course [rad] that a vehicle moving at ``u`` through
the water needs for its velocity over ground to point along ``chi``: the current's
component across ``chi`` (to starboard) must be cancelled, ``u sin(crab) = -c_perp``;
:func:`surge_for` the speed through the water that makes that velocity over ground a given
speed.

Frames and units: NED metres (x north, y east), headings in radians clockwise from north,
time in seconds, speeds in m/s. Pure: time is an argument.
"""

from __future__ import annotations

import math

MAX_DT = 1.0
"""Longest step [s] between two GNSS samples whose velocity is used (10 sensor periods)."""


def crab_angle(current: tuple[float, float], chi: float, u: float) -> float:
    """Crab angle [rad, + = clockwise] = heading minus ``chi`` [rad] that makes the velocity
    over ground of a vehicle at surge ``u`` [m/s] through the current ``current`` (north,
    east) [m/s] point along ``chi``: ``-asin(c_perp / u)``, ``c_perp`` the current's
    component to starboard of ``chi``. A current across faster than ``u`` (or ``u <= 0``)
    gives the limit +-pi/2 (its sign; 0 without a current across)."""
    c_perp = -math.sin(chi) * current[0] + math.cos(chi) * current[1]
    if u <= 0.0:
        return -math.copysign(math.pi / 2, c_perp) if c_perp else 0.0
    return -math.asin(max(-1.0, min(1.0, c_perp / u)))


def surge_for(current: tuple[float, float], chi: float, v_ground: float) -> float:
    """Speed through the water [m/s] that gives a velocity over ground of ``v_ground``
    [m/s] along ``chi`` [rad] in the current ``current`` (north, east) [m/s], with the crab
    angle of :func:`crab_angle`: ``sqrt((v_ground - c_along)^2 + c_perp^2)`` (a current
    along ``chi`` faster than ``v_ground`` counts as ``c_along = v_ground``: the vehicle
    is not asked to go astern)."""
    c, s = math.cos(chi), math.sin(chi)
    c_along = c * current[0] + s * current[1]
    c_perp = -s * current[0] + c * current[1]
    return math.hypot(max(0.0, v_ground - c_along), c_perp)


class CurrentEstimator:
    """Low-passed water current [m/s, NED] from GNSS positions, heading and surge (module
    docstring). ``time_constant`` [s]: the sum of the two first-order stages' (tau/2 each)."""

    def __init__(self, time_constant: float) -> None:
        if not time_constant > 0.0:
            raise ValueError(f"time_constant must be > 0, got {time_constant!r}")
        self.time_constant = time_constant
        self._last: tuple[float, float, float, float, float] | None = None  # t, x, y, vw_n, vw_e
        self._used = 0.0  # time covered by the samples used so far [s]
        self._c1: tuple[float, float] = (0.0, 0.0)  # first stage [m/s]
        self._c: tuple[float, float] | None = None  # second stage: the estimate [m/s]

    @property
    def current(self) -> tuple[float, float] | None:
        """The estimate (north, east) [m/s]; None until samples covering ``time_constant /
        2`` were used (the running means' start: after 1 s of 10 Hz fixes of 0.1 m the
        mean is still within about 0.14 m/s, a crab angle of 16 deg at 0.5 m/s)."""
        return self._c if self._used >= 0.5 * self.time_constant else None

    def reset(self) -> None:
        """Forget everything (the next samples start a new running mean)."""
        self._last = None
        self._used = 0.0
        self._c1 = (0.0, 0.0)
        self._c = None

    def update(self, t: float, x: float, y: float, heading: float, surge: float,
               hold: bool = False) -> None:
        """A sample at ``t`` [s]: GNSS position ``x``, ``y`` [m, NED], heading [rad] and
        surge [m/s] through the water; with ``hold`` it only becomes the reference of the
        next one (the estimate is held)."""
        vw_n, vw_e = surge * math.cos(heading), surge * math.sin(heading)
        last, self._last = self._last, (t, x, y, vw_n, vw_e)
        if last is None or hold:
            return
        t1, x1, y1, vn1, ve1 = last
        dt = t - t1
        if not 0.0 < dt <= MAX_DT:
            return
        cn = (x - x1) / dt - 0.5 * (vw_n + vn1)
        ce = (y - y1) / dt - 0.5 * (vw_e + ve1)
        self._used += dt
        a = dt / min(0.5 * self.time_constant, self._used)  # 1 on the first sample
        n1, e1 = self._c1
        self._c1 = n1, e1 = (n1 + a * (cn - n1), e1 + a * (ce - e1))
        n2, e2 = self._c if self._c is not None else self._c1
        self._c = (n2 + a * (n1 - n2), e2 + a * (e1 - e2))
