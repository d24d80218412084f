"""How a follower's start went, from ground truth: where it was relative to the leaders,
how close it came to one, when it settled behind them, and what its modes were.

Frames: local NED [m] in the truth table; the *formation frame* of the truth (origin at the
leaders' midpoint, x perpendicular to their baseline, forward = port-to-starboard leader
turned 90 deg to port, y to starboard) for ``qx``, ``qy``. The errors ``eps``, ``delta``
come from the true ranges (:func:`sitl.results.metrics.true_errors`), which are the same on
both sides of the baseline: ``behind`` (``qx < 0``) is what tells the goal from its mirror.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl.results.metrics import true_errors, true_ranges
from sitl.results.scoring import PAPER_IDS, RunResult


def truth_formation_frame(truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The follower's true (qx, qy) [m] per truth row (leader 2 to port, 3 to starboard)."""
    mx, my = 0.5 * (truth["x2"] + truth["x3"]), 0.5 * (truth["y2"] + truth["y3"])
    sx, sy = truth["x3"] - truth["x2"], truth["y3"] - truth["y2"]
    n = np.hypot(sx, sy)
    sx, sy = sx / n, sy / n  # to starboard
    fx, fy = sy, -sx  # forward: starboard turned 90 deg to port (NED, clockwise headings)
    dx, dy = truth["x1"] - mx, truth["y1"] - my
    return dx * fx + dy * fy, dx * sx + dy * sy


@dataclass(frozen=True)
class StartScore:
    """``closest`` [m]: the follower's least true distance to a leader over the run;
    ``t_settled`` [s]: from when on it stayed behind the baseline with |eps|, |delta| within
    ``tol`` to the end (nan: never); ``max_error_after_settle`` [m]: the largest |eps| or
    |delta| at or after the mission's settle time; ``behind_at_end``; ``modes``: the
    follower's modes in order (the initial one first); ``t_in_formation`` [s]: its first
    entry into in_formation (nan: never); ``wrong_in_formation``: in_formation was reported
    at some time the truth was in front of the baseline or outside ``2 tol``."""

    closest: float
    t_settled: float
    max_error_after_settle: float
    behind_at_end: bool
    modes: tuple[str, ...]
    t_in_formation: float
    wrong_in_formation: bool


def _in_formation_times(res: RunResult, t_end: float) -> list[tuple[float, float]]:
    """The follower's in_formation intervals [s]."""
    rows = [(t, mode) for t, sysid, mode, _ in res.modes if sysid == PAPER_IDS[0]]
    out = []
    for k, (t, mode) in enumerate(rows):
        if mode == "in_formation":
            out.append((t, rows[k + 1][0] if k + 1 < len(rows) else t_end))
    return out


def start_score(res: RunResult, d: float, settle_time: float, tol: float = 2.5) -> StartScore:
    """The :class:`StartScore` of a run with formation side ``d`` [m]."""
    truth = res.truth
    t = truth["t"]
    qx, _ = truth_formation_frame(truth)
    eps, delta = true_errors(truth, d)
    z2, z3 = true_ranges(truth)
    good = (qx < 0.0) & (np.abs(eps) <= tol) & (np.abs(delta) <= tol)
    bad = np.flatnonzero(~good)
    if len(bad) == 0:
        t_settled = float(t[0])
    elif bad[-1] + 1 < len(t):
        t_settled = float(t[bad[-1] + 1])
    else:
        t_settled = math.nan
    after = t >= settle_time
    err = np.maximum(np.abs(eps), np.abs(delta))
    spans = _in_formation_times(res, float(t[-1]))
    wrong = False
    for a, b in spans:
        sel = (t >= a) & (t <= b)
        wrong |= bool(np.any((qx[sel] >= 0.0) | (err[sel] > 2.0 * tol)))
    modes = tuple(mode for _, sysid, mode, _ in res.modes if sysid == PAPER_IDS[0])
    return StartScore(
        closest=float(np.min(np.minimum(z2, z3))),
        t_settled=t_settled,
        max_error_after_settle=float(np.max(err[after])) if after.any() else math.nan,
        behind_at_end=bool(qx[-1] < 0.0),
        modes=modes,
        t_in_formation=spans[0][0] if spans else math.nan,
        wrong_in_formation=wrong,
    )
