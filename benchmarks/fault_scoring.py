"""Scoring of one fault scenario run from ground truth and the mode log (both shells).

:func:`score_fault` takes a truth table (fields ``t, x1, y1, .., x3, y3, u1``), the mode
rows ``(t, sysid, mode, reason)`` and the fault's window, and returns the columns of the
fault tables in benchmarks/README.md:

- ``during_eps``, ``during_delta``: worst |eps|, |delta| [m] from the fault's start to its
  end (for good: to ``during_for`` s after the start);
- ``after_eps``, ``after_delta``: worst from 60 s after the end to 120 s after it [m]
  (nan for good);
- ``closest_2``, ``closest_3``: the follower's closest approach to each leader from the
  fault's start on [m];
- ``recover_s``: from the end until |eps|, |delta| <= 2 m for 30 s without a break [s]
  (nan for good; inf never);
- ``pause_s``: from the start until both leaders are ``paused`` at once [s] (inf never);
- ``moved_m``: the follower's largest distance from its position at the fault's start
  before it holds (its surge under 0.02 m/s after the leaders paused, or for good) [m];
- ``lost_n``: the follower's entries into ``lost`` from the start to 60 s after the end;
- ``modes``: the mode sequence from the start on, "f:" follower, "2:"/"3:" leaders.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sitl.results.metrics import true_errors, true_ranges

AFTER = (60.0, 120.0)  # the "after" window [s after the end]
SETTLED = 2.0  # [m] "back within"
HOLD = 30.0  # [s] "and stays there"


def recovery(t: np.ndarray, ok: np.ndarray, t0: float, hold: float = HOLD) -> float:
    """Seconds after ``t0`` until ``ok`` holds for ``hold`` s without a break (inf never)."""
    start = None
    for ti, oi in zip(t[t >= t0], ok[t >= t0], strict=True):
        if not oi:
            start = None
        elif start is None:
            start = ti
        if start is not None and ti - start >= hold:
            return float(start - t0)
    return math.inf


def _worst(a: np.ndarray, sel: np.ndarray) -> float:
    return float(np.abs(a[sel]).max()) if sel.any() else math.nan


def both_paused_at(modes: Sequence[tuple], t0: float) -> float:
    """First time at or after ``t0`` [s] that both leaders are ``paused`` (inf never)."""
    state = {2: "", 3: ""}
    for t, sysid, mode, _ in modes:
        if sysid in state:
            state[sysid] = mode
            if t >= t0 and all(m == "paused" for m in state.values()):
                return float(t)
    return math.inf


def mode_sequence(modes: Sequence[tuple], t0: float) -> str:
    """The modes entered from ``t0`` [s] on, in order, "f:" follower, "2:"/"3:" leaders."""
    tag = {1: "f", 2: "2", 3: "3"}
    return " ".join(f"{tag.get(s, s)}:{m}" for t, s, m, _ in modes if t >= t0)


def score_fault(truth: np.ndarray, modes: Sequence[tuple], start: float, end: float | None,
                d: float = 13.0, during_for: float = 180.0) -> dict[str, float | str]:
    """The columns of the module docstring for a fault from ``start`` to ``end`` [s]
    (None = for good) on a formation of side ``d`` [m]."""
    t = truth["t"]
    eps, delta = true_errors(truth, d)
    z2, z3 = true_ranges(truth)
    stop = start + during_for if end is None else end
    during = (t >= start) & (t <= stop)
    from_start = t >= start
    out: dict[str, float | str] = {
        "during_eps": _worst(eps, during), "during_delta": _worst(delta, during)}
    if end is None:
        out.update(after_eps=math.nan, after_delta=math.nan, recover_s=math.nan)
    else:
        after = (t >= end + AFTER[0]) & (t <= end + AFTER[1])
        ok = (np.abs(eps) <= SETTLED) & (np.abs(delta) <= SETTLED)
        out.update(after_eps=_worst(eps, after), after_delta=_worst(delta, after),
                   recover_s=recovery(t, ok, end))
    out["closest_2"] = float(z2[from_start].min())
    out["closest_3"] = float(z3[from_start].min())
    paused = both_paused_at(modes, start)
    out["pause_s"] = paused - start
    k = int(np.searchsorted(t, start))
    moved = np.hypot(truth["x1"] - truth["x1"][k], truth["y1"] - truth["y1"][k])
    still = np.nonzero((t > max(start, min(paused, t[-1]))) & (np.abs(truth["u1"]) < 0.02))[0]
    k_hold = int(still[0]) if len(still) else len(t) - 1
    out["moved_m"] = float(moved[k:k_hold + 1].max())
    horizon = math.inf if end is None else end + AFTER[0]
    out["lost_n"] = float(sum(1 for tm, s, m, _ in modes
                              if s == 1 and m == "lost" and start <= tm <= horizon))
    out["modes"] = mode_sequence(modes, start)
    return out
