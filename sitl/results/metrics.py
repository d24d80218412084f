"""Scoring a run from ground truth (the world's positions, never the vehicles' estimates)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sitl.mission import Criteria


def true_errors(truth: np.ndarray, d: float) -> tuple[np.ndarray, np.ndarray]:
    """eps, delta [m] per row of a truth array with columns t, x1, y1, .., x2, y2, .., x3, y3.

    ``truth`` is a structured array with fields ``x1, y1, x2, y2, x3, y3``.
    """
    z2 = np.hypot(truth["x2"] - truth["x1"], truth["y2"] - truth["y1"])
    z3 = np.hypot(truth["x3"] - truth["x1"], truth["y3"] - truth["y1"])
    return 0.5 * (z2 + z3) - d, z3 - z2


def is_following(row: np.void) -> bool:
    """True when the follower is behind the segment joining the leaders (following motion).

    "Behind" is measured against the leaders' mean heading: the follower's offset from the
    leaders' midpoint has a negative component along that heading.
    """
    mid_n = 0.5 * (row["x2"] + row["x3"])
    mid_e = 0.5 * (row["y2"] + row["y3"])
    hdg = math.atan2(math.sin(row["psi2"]) + math.sin(row["psi3"]),
                     math.cos(row["psi2"]) + math.cos(row["psi3"]))
    along = (row["x1"] - mid_n) * math.cos(hdg) + (row["y1"] - mid_e) * math.sin(hdg)
    return bool(along < 0.0)


def compute_metrics(
    truth: np.ndarray, d: float, settle_time: float, criteria: Criteria
) -> dict[str, float | bool]:
    eps, delta = true_errors(truth, d)
    t = truth["t"]
    after = t >= settle_time
    if not after.any():
        raise ValueError("the run ended before the settle time")
    e, dl = eps[after], delta[after]
    last = t >= t[-1] - criteria.converge_window
    converged = bool(
        np.all(np.abs(eps[last]) <= criteria.converge_tol)
        and np.all(np.abs(delta[last]) <= criteria.converge_tol)
    )
    gap = np.hypot(truth["x2"] - truth["x3"], truth["y2"] - truth["y3"])[after] - d
    return {
        "leaders_gap_max": float(np.max(np.abs(gap))),
        "eps_rms": float(np.sqrt(np.mean(e**2))),
        "eps_max": float(np.max(np.abs(e))),
        "eps_mean": float(np.mean(e)),
        "delta_rms": float(np.sqrt(np.mean(dl**2))),
        "delta_p95": float(np.percentile(np.abs(dl), 95)),
        "delta_max": float(np.max(np.abs(dl))),
        "converged": converged,
        "following": bool(is_following(truth[-1])),
    }


def check_criteria(metrics: dict, criteria: Criteria) -> list[str]:
    """Names of the pass criteria that failed (empty: the mission passed)."""
    failed: list[str] = []
    for key in ("eps_max", "eps_rms", "delta_max", "delta_p95"):
        bound = getattr(criteria, key)
        if bound is not None and not metrics[key] <= bound:
            failed.append(f"{key} = {metrics[key]:.3f} m > {bound} m")
    if criteria.require_converged and not metrics["converged"]:
        failed.append("not converged")
    if criteria.require_following and not metrics["following"]:
        failed.append("follower ended in the leading position")
    return failed


def summarize(values: Sequence[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    return {"min": float(a.min()), "mean": float(a.mean()), "max": float(a.max())}
