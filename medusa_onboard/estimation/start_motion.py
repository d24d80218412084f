"""What the follower does before its position is known: a motion safe on both mirrors.

With range-only to two leaders the position is known up to its mirror across the leaders'
baseline: ``qy`` and ``|qx|`` are known (they give both ranges), the sign of ``qx`` is not.
The formation law cannot help: it acts on the two ranges only, which are the same on both
mirrors, so a follower in front of the leaders is held at the mirror of its goal, in front
of them, for ever; and steering on the wrong mirror can take it into a leader.

So, until the robust start (:mod:`medusa_onboard.estimation.start_fit`) is consistent and
its estimate is behind the baseline, the follower does not run the law. Relative to the
formation it moves along the formation heading:

- before the fit, on the shortest recent range ``z_min`` alone (multipath only lengthens
  a range): forwards while it is above ``d + 1`` m (``along_gain (z_min - d)``, at most
  ``forward_speed``), back at ``min_speed`` while it is between ``clearance + 2`` m and
  ``d - 1`` m, else at the formation's pace;
- with a fit whose side is unknown: back at ``min_speed`` while ``|qx|`` is under
  ``L + max_fallback`` (``L = sqrt(3)/2 d``, the goal's distance from the baseline),
  forwards to there from farther (both one way, see below);
- with the side known: towards the goal's ``qx = -L`` (``along_gain (-L - qx)``, at most
  ``forward_speed`` forwards and ``back_speed`` backwards).

Sideways it moves into a *lane*: the centre line between the leaders (``y = 0``, ``d/2``
from both) when it is between them and they are at least ``2 clearance`` apart, else the
line ``clearance + 1`` m outside the
nearer leader. Why this is safe on both mirrors:

- sideways, it only moves away from the nearer leader's line (towards the centre from
  inside, outwards from outside), whatever the sign of ``qx``; between leaders closer than
  ``2 clearance`` it must cross one's line to its outside lane, which it does only while
  ``|qx|`` is above ``clearance`` (at full speed above ``clearance + 2`` m);
- forwards (before the fit, or beyond ``L + max_fallback``): behind, towards the goal, not
  closer than ``d`` to the nearer leader or ``L + max_fallback`` to the baseline; in front,
  away from the leaders;
- backwards: behind, away from the leaders; in front, the leaders come
  towards it, so it falls back at full speed only in its lane (where they pass at least
  ``clearance`` away) or while ``|qx|`` is above ``clearance + 2`` m, and slows to zero
  relative speed (the formation's pace) as ``|qx|`` shrinks to ``clearance`` out of its
  lane: it then only moves sideways until it is in its lane.

The motion along x is also what resolves the mirror: the ranges change at ``vx qx / z``,
with opposite signs on the two mirrors, which the fit tells apart within a few ranging
cycles; it has to be one way (a motion that turns back on itself brings no evidence),
hence the steady fall-back while the side is unknown, up to ``max_fallback`` beyond the
goal's distance (3 m: 20 s at 0.15 m/s, enough for the fit on a clean channel; then it keeps
the formation's pace, and the ranges there, against those before, decide). Once the fit
is consistent the sign of ``qx`` is known: a follower in front goes on towards ``-L``
(through its lane), one behind is handed to the law. On an ordinary start at its goal the
cost is the fall-back until then (at most ``max_fallback``), which the law makes up.

A slot (issue 19; ``goal`` (x, y) given): ``L`` is the slot's distance behind the
baseline, ``d`` in the range tests before the fit is the slot's range to its nearer leader,
and the lane between the leaders is centred on the slot's lateral offset (kept at least
``clearance`` inside each leader's line), so followers with slots side by side keep apart
while they start. ``goal`` None: the paper's apex, bit for bit.

Frames: formation frame (x along the formation heading ``psi_f``, y to starboard) for the
relative velocity [m/s]; NED (heading clockwise from north) for the command. Pure.
"""

from __future__ import annotations

import math

from medusa_onboard.estimation.start_fit import StartConfig


def lane(qy: float, d: float, cfg: StartConfig, y_goal: float = 0.0) -> tuple[float, float]:
    """The lane for lateral position ``qy`` [m]: (its centre [m], its half-width [m]).
    Between the leaders it is centred on ``y_goal`` (the slot's lateral offset [m], clipped
    to ``clearance`` inside the leaders' lines) and its half-width keeps it that far inside;
    outside them, ``clearance + 1`` m out from the nearer leader's line, or the slot's
    offset when that is farther out."""
    half = 0.5 * d
    if abs(qy) < half and half >= cfg.clearance:
        inner = half - cfg.clearance
        centre = max(-inner, min(inner, y_goal))
        return centre, inner - abs(centre)
    side = 1.0 if qy >= 0.0 else -1.0
    return side * max(half + cfg.clearance + 1.0, side * y_goal), 1.0


def start_velocity(
    q: tuple[float, float] | None, side_known: bool, d: float, cfg: StartConfig,
    nearest: float | None = None, goal: tuple[float, float] | None = None,
) -> tuple[float, float]:
    """Velocity relative to the formation (x forward, y to starboard) [m/s] for a follower
    at ``q`` [m] (formation frame). ``side_known``: the sign of ``qx`` is right (the fit is
    consistent); else only ``|qx|`` and ``qy`` are used, and the motion is the one towards
    the goal on the hypothesis behind the baseline, made safe on the one in front. ``q``
    None (no fit yet): along x only, on ``nearest`` (the shortest recent range [m], None:
    none: the formation's pace): forwards while it is above ``d + 1`` m (behind, the goal
    is still ahead and the nearer leader more than d away; in front, that is away from
    the leaders), back at ``min_speed`` while it is between ``clearance + 2`` m and
    ``d - 1`` m (behind, towards the goal; in front, the leaders come, but it stops
    ``clearance + 2`` m from the nearer), else at the formation's pace. ``goal``: the
    slot's position [m] (None: the paper's apex; module docstring)."""
    if goal is None:
        big_l, y_goal, r_near = math.sqrt(3.0) / 2.0 * d, 0.0, d
    else:
        big_l, y_goal = -goal[0], goal[1]
        r_near = math.hypot(goal[0], abs(goal[1]) - 0.5 * d)  # to the nearer leader
    if q is None:
        if nearest is None:
            return 0.0, 0.0
        if nearest > r_near + 1.0:
            return min(cfg.forward_speed, cfg.along_gain * (nearest - r_near)), 0.0
        if cfg.clearance + 2.0 < nearest < r_near - 1.0:
            return -cfg.min_speed, 0.0
        return 0.0, 0.0
    if side_known:
        vx = max(-cfg.back_speed, min(cfg.forward_speed, cfg.along_gain * (-big_l - q[0])))
    elif abs(q[0]) < big_l + cfg.max_fallback:
        vx = -cfg.min_speed  # the relative motion that tells the mirrors apart
    else:  # as far as it falls back, or farther: forwards to there (away, if in front)
        vx = min(cfg.forward_speed, cfg.along_gain * (abs(q[0]) - big_l - cfg.max_fallback))
    y_lane, width = lane(q[1], d, cfg, y_goal)
    off = y_lane - q[1]
    vy = max(-cfg.lateral_speed, min(cfg.lateral_speed, cfg.lateral_gain * off))
    near = max(0.0, min(1.0, (abs(q[0]) - cfg.clearance) / 2.0))  # 0 within clearance
    maybe_ahead = not side_known or q[0] > -cfg.mirror_merge  # merged mirrors: either side
    if vx < 0.0 and maybe_ahead and abs(off) > width:
        vx *= near  # the leaders may be coming towards it, and it is out of its lane
    if abs(q[1]) < 0.5 * d and y_lane != 0.0:
        vy *= near  # leaders too close for a lane between them: it crosses a leader's line
    return vx, vy


def to_command(
    v_rel: tuple[float, float], psi_f: float, v_f: float
) -> tuple[float, float]:
    """(speed [m/s], heading [rad, NED]) through the water that gives the velocity
    ``v_rel`` [m/s] relative to a formation moving at ``v_f`` [m/s] on ``psi_f`` [rad]."""
    vx = v_f + v_rel[0]
    vy = v_rel[1]
    return math.hypot(vx, vy), psi_f + math.atan2(vy, vx)
