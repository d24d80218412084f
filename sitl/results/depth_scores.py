"""Scores of a run under water, from ground truth: how well the follower tracked its depth
plan. The formation's own errors (eps, delta) stay horizontal (:mod:`.metrics`)."""

from __future__ import annotations

import numpy as np

RATE_CHANGE = 1e-3
"""A change of the plan reference's rate larger than this [m/s] starts a new segment."""

DIVED = 0.5
"""A run "dived" when the follower's true depth went below this [m]."""


def dived(truth: np.ndarray) -> bool:
    """True when the truth has the follower's depth and it went deeper than :data:`DIVED`.
    (Here, not with the depth figures, so that scoring a run imports no matplotlib.)"""
    names = truth.dtype.names or ()
    return "z1" in names and bool(np.nanmax(truth["z1"]) > DIVED)


def plan_changes(t: np.ndarray, depth_ref: np.ndarray) -> np.ndarray:
    """Times [s] where the depth reference starts to change, jumps or stops: where its rate
    changes by more than :data:`RATE_CHANGE` between rows (and where it turns on)."""
    ok = np.isfinite(depth_ref)
    ref = np.where(ok, depth_ref, 0.0)
    rate = np.diff(ref) / np.maximum(np.diff(t), 1e-9)
    jump = np.abs(np.diff(rate)) > RATE_CHANGE
    on = ok[1:] & ~ok[:-1]
    return np.concatenate([t[1:-1][jump], t[1:][on]])


def depth_error(truth: np.ndarray, est: np.ndarray, after: float = 20.0) -> dict[str, float]:
    """The follower's true depth against its plan's reference (``depth_ref`` of the estimate
    log, while the depth loop flies), from ``after`` s after each change of the reference
    (a step's or ramp's start and end) on: ``depth_err_p95``, ``depth_err_max`` [m], the
    deepest true depth ``depth_max`` [m]; nan when the loop never flew that long."""
    t = est["t"]
    ref = est["depth_ref"]
    z = np.interp(t, truth["t"], truth["z1"])
    use = np.isfinite(ref)
    for tc in plan_changes(t, ref):
        use &= ~((t >= tc) & (t < tc + after))
    err = np.abs(z - ref)[use]
    nan = float("nan")
    return {"depth_err_p95": float(np.percentile(err, 95)) if err.size else nan,
            "depth_err_max": float(err.max()) if err.size else nan,
            "depth_max": float(np.nanmax(truth["z1"]))}
