"""The formation's progress along its planned centre path, from the piggybacked headings.

The follower carries the mission plan: the centre path and the formation speed ``v_f``.
The leaders' centre moves along that path at about ``v_f`` (their coordination keeps them
abreast and on schedule), so its arc length is ``s(t) = s_ref + v_f (t - t_ref)``, and the
formation heading and turn rate are the path's: ``psi_f = heading(s)``,
``omega = v_f kappa(s)`` (kappa + = clockwise, NED). Compared with a constant-velocity
filter on the headings, this knows when a turn starts and when it ends, also through a long
run of lost replies: the filter extrapolates the turn rate past the end of a turn and
notices a turn only after a few headings.

Each heading ``h`` a leader piggybacks (with ``piggyback = "path"`` on the leaders, the
tangent of its path at its along-path point, which is the centre path's tangent at the
same arc length) corrects ``s``: of the arc lengths within ``window`` of the prediction
whose path heading is within ``match_tol`` of ``h``, the nearest one ``s*`` is taken, and
``s`` moves ``gain (s* - s_pred)`` towards it. On a straight leg every point matches and
nothing changes; on a turn, and where a leg meets a turn, the heading pins ``s`` down. A
heading that matches nowhere in the window (the leaders left their plan, or piggyback
their compass) changes nothing and is counted; after ``max_mismatches`` in a row the
estimate is not ``synced`` and its user falls back to its heading filter, until a heading
matches again.

Mission time 0 is the leaders' start at ``s = 0`` (the simulator's clock; on vehicles the
plan's start time on the shared clock); the first heading that matches makes the
estimate ``synced``. Pure: no I/O, no clock of its own.
"""

from __future__ import annotations

import math

from pydantic import Field

from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.common.config import Model
from medusa_onboard.guidance.paths import Path

DEG = math.pi / 180.0


class PathProgressConfig(Model):
    """Tuning of :class:`PathProgress`."""

    window: float = Field(40.0, gt=0, description="search +-this around the prediction [m]")
    step: float = Field(0.25, gt=0, description="search resolution [m]")
    match_tol: float = Field(
        1.5 * DEG, gt=0,
        description="a path heading this close to the piggybacked one matches [rad] (the "
        "heading byte's half step is 0.7 deg)",
    )
    gain: float = Field(0.8, gt=0, le=1, description="share of the correction applied")
    max_mismatches: int = Field(
        3, ge=1, description="headings in a row matching nowhere before it is not synced"
    )


class PathProgress:
    """Arc length [m] of the formation's centre on its planned path over time [s]."""

    def __init__(self, cfg: PathProgressConfig, path: Path, v_f: float) -> None:
        if v_f <= 0:
            raise ValueError("the planned formation speed v_f must be positive")
        self.cfg = cfg
        self.path = path
        self.v_f = v_f
        self.t_ref = 0.0
        self.s_ref = 0.0
        self.matched = 0
        self.mismatched = 0
        self._in_a_row = 0

    @property
    def synced(self) -> bool:
        """A heading matched, and not ``max_mismatches`` in a row since."""
        return self.matched > 0 and self._in_a_row < self.cfg.max_mismatches

    def s(self, t: float) -> float:
        """Predicted arc length [m] at ``t`` [s], within the path."""
        return min(self.path.length, max(0.0, self.s_ref + self.v_f * (t - self.t_ref)))

    def hold(self, dt: float) -> None:
        """The formation stood still for ``dt`` [s] (its leaders paused): the prediction
        keeps its arc length over that time."""
        self.t_ref += dt

    def heading(self, t: float) -> tuple[float, float]:
        """(psi_f [rad], omega [rad/s]) of the formation at ``t`` [s]; omega is 0 past the
        end of the path."""
        s = self.s(t)
        omega = 0.0 if s >= self.path.length else self.v_f * self.path.curvature(s)
        return self.path.heading(s), omega

    def nearest_match(self, s_pred: float, h: float) -> float | None:
        """The arc length nearest ``s_pred`` within ``window`` whose path heading is within
        ``match_tol`` of ``h`` [rad], or None."""
        cfg, path = self.cfg, self.path
        for k in range(int(cfg.window / cfg.step) + 1):
            for s in ((s_pred,) if k == 0 else (s_pred - k * cfg.step, s_pred + k * cfg.step)):
                if 0.0 <= s <= path.length and abs(wrap_pi(path.heading(s) - h)) <= cfg.match_tol:
                    return s
        return None

    def update(self, t: float, h: float) -> bool:
        """Correct with heading ``h`` [rad] dated ``t`` [s]; False (and counted) when it
        matches nowhere near the prediction, or is older than the last correction."""
        if t < self.t_ref:
            return False
        s_pred = self.s(t)
        s_star = self.nearest_match(s_pred, h)
        if s_star is None:
            self.mismatched += 1
            self._in_a_row += 1
            return False
        self.s_ref = s_pred + self.cfg.gain * (s_star - s_pred)
        self.t_ref = t
        self.matched += 1
        self._in_a_row = 0
        return True
