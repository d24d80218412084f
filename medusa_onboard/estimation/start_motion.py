"""What the follower does before its position is known: a motion safe on both mirrors.

With range-only to two leaders the position is known up to its mirror across the leaders'
baseline: ``qy`` and ``|qx|`` are known (they give both ranges), the sign of ``qx`` is not.
The formation law cannot help: it acts on the two ranges only, which are the same on both
mirrors, so a follower in front of the leaders is held at the mirror of its goal, in front
of them, for ever; and steering on the wrong mirror can take it into a leader.

So, until the robust start (:mod:`medusa_onboard.estimation.start_fit`) is consistent and
its estimate is behind the baseline, the follower does not run the law. It moves, relative
to the formation, backwards (``-back_speed`` along the formation heading) and sideways into a
*lane*: the centre line between the leaders (``y = 0``, ``d/2`` from both) when it is
between them and the leaders are at least ``2 clearance`` apart, else the line
``clearance + 1`` m outside the nearer leader. Why this is safe on both mirrors:

- sideways, it only moves away from the nearer leader's line (towards the centre from
  inside, outwards from outside), whatever the sign of ``qx``;
- backwards is away from the leaders if it is behind them; if it is in front, the leaders
  come towards it, so it falls back at full speed only in its lane (where the leaders pass
  at least ``clearance`` away) or while ``|qx|`` is above ``clearance + 2`` m, and slows to
  zero relative speed (it keeps the formation's pace) as ``|qx|`` shrinks to ``clearance``
  out of its lane: it then only moves sideways until it is in its lane.

Falling back is also what resolves the mirror: behind the baseline both ranges grow, in
front of it they shrink, at ``back_speed |qx| / z`` each, which the fit tells apart within
a few ranging cycles. The cost on an ordinary start (at its goal) is the distance fallen
back meanwhile (``back_speed`` times the time to consistency, 2-4 m), which the law makes up.

Frames: formation frame (x along the formation heading ``psi_f``, y to starboard) for the
relative velocity [m/s]; NED (heading clockwise from north) for the command. Pure.
"""

from __future__ import annotations

import math

from medusa_onboard.estimation.start_fit import StartConfig


def lane(qy: float, d: float, cfg: StartConfig) -> tuple[float, float]:
    """The lane for lateral position ``qy`` [m]: (its centre [m], its half-width [m])."""
    half = 0.5 * d
    if abs(qy) < half and half >= 2.0 * cfg.clearance:
        return 0.0, half - cfg.clearance
    side = 1.0 if qy >= 0.0 else -1.0
    return side * (half + cfg.clearance + 1.0), 1.0


def start_velocity(
    abs_qx: float | None, qy: float | None, d: float, cfg: StartConfig
) -> tuple[float, float]:
    """Velocity relative to the formation (x forward, y to starboard) [m/s] for a follower
    ``abs_qx`` [m] from the baseline and at ``qy`` [m] across it (None: not known yet: fall
    back slowly, no lateral motion)."""
    if abs_qx is None or qy is None:
        return -0.5 * cfg.back_speed, 0.0
    y_lane, width = lane(qy, d, cfg)
    off = y_lane - qy
    vy = max(-cfg.lateral_speed, min(cfg.lateral_speed, cfg.lateral_gain * off))
    if abs(off) <= width:
        return -cfg.back_speed, vy
    margin = 2.0
    scale = max(0.0, min(1.0, (abs_qx - cfg.clearance) / margin))
    return -cfg.back_speed * scale, vy


def to_command(
    v_rel: tuple[float, float], psi_f: float, v_f: float
) -> tuple[float, float]:
    """(speed [m/s], heading [rad, NED]) through the water that gives the velocity
    ``v_rel`` [m/s] relative to a formation moving at ``v_f`` [m/s] on ``psi_f`` [rad]."""
    vx = v_f + v_rel[0]
    vy = v_rel[1]
    return math.hypot(vx, vy), psi_f + math.atan2(vy, vx)
