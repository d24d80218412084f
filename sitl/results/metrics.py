"""Scoring a run from ground truth (the world's positions, never the vehicles' estimates)."""

from __future__ import annotations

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


def behind_leaders(truth: np.ndarray) -> np.ndarray:
    """Per row: True when the follower is behind the segment joining the leaders.

    "Behind" is measured against the leaders' mean (circular) heading: the follower's offset
    from the leaders' midpoint (local NED metres) has a negative component along it.
    """
    mid_n = 0.5 * (truth["x2"] + truth["x3"])
    mid_e = 0.5 * (truth["y2"] + truth["y3"])
    hdg = np.arctan2(np.sin(truth["psi2"]) + np.sin(truth["psi3"]),
                     np.cos(truth["psi2"]) + np.cos(truth["psi3"]))
    along = (truth["x1"] - mid_n) * np.cos(hdg) + (truth["y1"] - mid_e) * np.sin(hdg)
    return along < 0.0


def formation_bounds(criteria: Criteria) -> tuple[float, float]:
    """The |eps|, |delta| bounds [m] of "in formation": the criteria's ``eps_max`` and
    ``delta_max`` where the mission sets them, else ``converge_tol``."""
    tol = criteria.converge_tol
    return (criteria.eps_max if criteria.eps_max is not None else tol,
            criteria.delta_max if criteria.delta_max is not None else tol)


def in_formation(truth: np.ndarray, d: float, criteria: Criteria) -> np.ndarray:
    """Per row: the follower holds its place, |eps| and |delta| within
    :func:`formation_bounds` and behind the leaders (:func:`behind_leaders`)."""
    eps, delta = true_errors(truth, d)
    eps_tol, delta_tol = formation_bounds(criteria)
    return (np.abs(eps) <= eps_tol) & (np.abs(delta) <= delta_tol) & behind_leaders(truth)


def compute_metrics(
    truth: np.ndarray, d: float, settle_time: float, criteria: Criteria
) -> dict[str, float | bool]:
    """Formation metrics [m] from ground truth over the rows at or after ``settle_time`` [s].

    ``following_fraction`` is the fraction of those rows :func:`in_formation` (rows are
    equally spaced in time, so it is a fraction of the time); ``following`` is that fraction
    reaching ``criteria.following_fraction_min``.
    """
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
    following_fraction = float(np.mean(in_formation(truth[after], d, criteria)))
    return {
        "leaders_gap_max": float(np.max(np.abs(gap))),
        "eps_rms": float(np.sqrt(np.mean(e**2))),
        "eps_max": float(np.max(np.abs(e))),
        "eps_mean": float(np.mean(e)),
        "delta_rms": float(np.sqrt(np.mean(dl**2))),
        "delta_p95": float(np.percentile(np.abs(dl), 95)),
        "delta_max": float(np.max(np.abs(dl))),
        "converged": converged,
        "following_fraction": following_fraction,
        "following": following_fraction >= criteria.following_fraction_min,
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
        eps_tol, delta_tol = formation_bounds(criteria)
        failed.append(
            f"following_fraction = {metrics['following_fraction']:.3f} < "
            f"{criteria.following_fraction_min}: in formation (|eps| <= {eps_tol} m, "
            f"|delta| <= {delta_tol} m, behind the leaders) too little of the time after "
            "settling"
        )
    return failed


def summarize(values: Sequence[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    return {"min": float(a.min()), "mean": float(a.mean()), "max": float(a.max())}
