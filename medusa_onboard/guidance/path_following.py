"""Path following for one leader (an underactuated surface vehicle with surge and heading loops).

Guidance law: integral line-of-sight (ILOS) with a constant lookahead distance,

    psi_ref = chi_p(gamma) - atan((e + sigma * e_int) / Delta),
    e_int'  = Delta * e / ((e + sigma * e_int)^2 + Delta^2),

where ``gamma`` is the arc length of the point of the path closest to the vehicle, ``chi_p``
the path's tangent heading there, ``e`` the cross-track error (+ = vehicle to starboard of the
path, so it steers to port) and ``Delta`` the lookahead distance. With ``sigma = 0`` this is
the plain lookahead-based LOS steering law (Breivik and Fossen, "Principles of guidance-based
path following in 2D and 3D", CDC 2005; Fossen, "Handbook of Marine Craft Hydrodynamics and
Motion Control", Wiley 2011, section 10.3.2). The integral term is Borhaug, Pavlov and
Pettersen, "Integral LOS control for path following of underactuated marine surface vessels
in the presence of constant ocean currents", CDC 2008: it removes the steady cross-track
offset caused by a current, by sideslip in turns or by heading-loop lag. It is only updated
while ``|e| < integral_zone`` (conditional integration), so a long approach does not wind it
up into an overshoot; the zone must exceed the plain-LOS offset ``Delta * tan(crab angle)``
(2 m with Delta = 5 m covers a cross current of 0.2 m/s at 0.5 m/s).

Frames and units: NED metres, headings in radians (0 = north, clockwise), time in seconds.
The output ``psi_ref`` goes to the heading inner loop; the surge reference is the caller's
(for a leader: ``(v_d + v_c) * speed_scale``, see :func:`offset_speed`).

Speed on an offset path: a leader on the path offset by ``l`` (+ = starboard) from a centre
path of signed curvature ``kappa`` (+ = turning clockwise) keeps abreast of a virtual point
moving at ``v`` along the centre path iff it moves at

    v_own = v * (1 - kappa * l).

On a left (anticlockwise, kappa = -1/R) turn the port leader (l = -d/2) is on the inside
(radius R - d/2) and slows down, the starboard one speeds up; mirrored on right turns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pydantic import Field

from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.common.config import Model
from medusa_onboard.guidance.paths import Path


class PathFollowingGains(Model):
    """Tunable parameters of :class:`PathFollower`."""

    lookahead: float = Field(
        5.0,
        gt=0,
        description="LOS lookahead distance Delta [m]: a vehicle e metres off the path points "
        "atan(e/Delta) towards it; smaller converges faster but overshoots more "
        "(5 m ~ 5 MEDUSA lengths, 10 s at 0.5 m/s)",
    )
    integral_gain: float = Field(
        0.2,
        ge=0,
        description="ILOS gain sigma [-] (0 = plain LOS): removes steady cross-track offsets",
    )
    integral_zone: float = Field(
        2.0,
        gt=0,
        description="the ILOS integral is updated only while |cross-track| < integral_zone [m] "
        "(conditional integration: no overshoot after a long approach)",
    )
    search_window: float = Field(
        20.0,
        gt=0,
        description="half-width [m] of the arc-length window searched around the predicted "
        "path parameter; must stay below half the distance between parts of the path "
        "that come close to each other (30 m for the 60 m lawnmower)",
    )
    done_distance: float = Field(
        0.5, ge=0, description="the path is done when gamma >= length - done_distance [m]"
    )
    max_dt: float = Field(
        1.0, gt=0, description="longest time step [s] integrated at once (after a pause)"
    )


def offset_speed(v_centre: float, curvature_centre: float, lateral_offset: float) -> float:
    """Speed [m/s] on the path offset by ``lateral_offset`` [m, + = starboard] from a centre
    path of signed curvature ``curvature_centre`` [1/m, + = clockwise] that keeps the vehicle
    abreast of a point moving at ``v_centre`` [m/s] on the centre path:
    ``v_centre * (1 - curvature_centre * lateral_offset)``."""
    return v_centre * (1.0 - curvature_centre * lateral_offset)


@dataclass(frozen=True, slots=True)
class PathFollowingOutput:
    """One step of :class:`PathFollower`.

    psi_ref:      heading reference [rad] for the inner loop, in [-pi, pi)
    gamma:        arc length [m] of the closest point of the followed path
    cross_track:  cross-track error [m], + = vehicle to starboard of the followed path
    done:         the end of the path is reached (``gamma >= length - done_distance``)
    gamma_base:   the same point's arc length on the path's base (centre) path [m]
                  (= gamma if the followed path is not an offset path)
    speed_scale:  ``ds_own / ds_base`` at gamma (``1 - kappa_base * lateral``, 1 if not offset):
                  multiply the centre-path speed by it to get this vehicle's surge reference
    """

    psi_ref: float
    gamma: float
    cross_track: float
    done: bool
    gamma_base: float
    speed_scale: float


class PathFollower:
    """Underactuated path following for a surface vehicle with surge-speed and heading
    references (output goes to the inner loops of a MEDUSA): integral line-of-sight guidance
    with a constant lookahead (module docstring). Deterministic; time is an argument.

    The first :meth:`step` projects onto the whole path; later steps search only
    ``gains.search_window`` metres around the previous parameter advanced by the vehicle's
    along-path speed, so the follower cannot jump to another leg of a lawnmower.
    """

    def __init__(self, path: Path, gains: PathFollowingGains) -> None:
        self.path = path
        self._gamma: float | None = None
        self._t = 0.0
        self._e_int = 0.0
        self.set_gains(gains)

    def set_gains(self, gains: PathFollowingGains) -> None:
        """Tuning from now on (a parameter set); the path parameter and integral are kept."""
        self.gains = gains
        self._delta = gains.lookahead
        self._sigma = gains.integral_gain
        self._zone = gains.integral_zone
        self._window = gains.search_window
        self._max_dt = gains.max_dt
        self._end = self.path.length - gains.done_distance

    @property
    def gamma(self) -> float | None:
        """Last path parameter [m] (``None`` before the first step)."""
        return self._gamma

    @property
    def integral(self) -> float:
        """ILOS integral state [m]."""
        return self._e_int

    def switch_path(self, path: Path) -> None:
        """Follow ``path`` from now on (the same base path at another offset: a new
        formation side), the parameter carried over through the base path's arc length so
        the next step searches near the same point, not the whole path; the integral is
        reset (the cross-track error jumps)."""
        g = self._gamma
        old = self.path
        self.path = path
        self._end = path.length - self.gains.done_distance
        self._e_int = 0.0
        if g is not None:
            self._gamma = min(path.length, max(0.0, path.from_base(old.to_base(g))))

    def reset(self) -> None:
        """Forget the path parameter and the integral (next step projects globally)."""
        self._gamma = None
        self._e_int = 0.0

    def step(
        self, t: float, x: float, y: float, psi: float, speed_along: float
    ) -> PathFollowingOutput:
        """Guidance for the vehicle at ``(x, y)`` [NED m] with heading ``psi`` [rad] and
        surge speed ``speed_along`` [m/s] at time ``t`` [s]."""
        path = self.path
        g_prev = self._gamma
        if g_prev is None:
            gamma, e = path.project((x, y))
            dt = 0.0
        else:
            dt = t - self._t
            dt = 0.0 if dt < 0.0 else self._max_dt if dt > self._max_dt else dt
            chi = path.heading(g_prev)
            hint = g_prev + speed_along * math.cos(psi - chi) * dt
            gamma, e = path.project((x, y), hint, self._window)
        self._t = t
        self._gamma = gamma
        delta = self._delta
        sigma = self._sigma
        if sigma > 0.0 and dt > 0.0 and -self._zone < e < self._zone:
            ee = e + sigma * self._e_int
            self._e_int += dt * delta * e / (ee * ee + delta * delta)
        psi_ref = wrap_pi(path.heading(gamma) - math.atan((e + sigma * self._e_int) / delta))
        return PathFollowingOutput(
            psi_ref,
            gamma,
            e,
            gamma >= self._end,
            path.to_base(gamma),
            path.speed_scale(gamma),
        )
