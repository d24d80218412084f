"""Scoring a run from ground truth (the world's positions; the vehicles' estimates only to
score the estimates themselves, :func:`estimator_errors`)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sitl.mission import Criteria, Mission

Slot = tuple[float, float]
"""A follower's desired ranges (r2, r3) [m] to the port and starboard leaders; None in
the functions below: the paper's (d, d)."""


def true_errors(truth: np.ndarray, d: float, slot: Slot | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """eps, delta [m] per row of a truth array with columns t, x1, y1, .., x2, y2, .., x3, y3.

    ``truth`` is a structured array with fields ``x1, y1, x2, y2, x3, y3``; ``slot``: the
    follower's (``guidance.slots.slot_errors``), None the paper's triangle.
    """
    z2, z3 = true_ranges(truth)
    if slot is None:
        return 0.5 * (z2 + z3) - d, z3 - z2
    r2, r3 = slot
    return 0.5 * (z2 + z3) - 0.5 * (r2 + r3), (z3 - z2) - (r3 - r2)


def true_ranges(truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """True ranges z2, z3 [m] from the follower to leaders 2 and 3, per truth row."""
    z2 = np.hypot(truth["x2"] - truth["x1"], truth["y2"] - truth["y1"])
    z3 = np.hypot(truth["x3"] - truth["x1"], truth["y3"] - truth["y1"])
    return z2, z3


def formation_heading(truth: np.ndarray) -> np.ndarray:
    """True formation heading [rad, NED]: the circular mean of the leaders' headings."""
    return np.arctan2(np.sin(truth["psi2"]) + np.sin(truth["psi3"]),
                      np.cos(truth["psi2"]) + np.cos(truth["psi3"]))


def behind_leaders(truth: np.ndarray) -> np.ndarray:
    """Per row: True when the follower is behind the segment joining the leaders.

    "Behind" is measured against :func:`formation_heading`: the follower's offset
    from the leaders' midpoint (local NED metres) has a negative component along it.
    """
    mid_n = 0.5 * (truth["x2"] + truth["x3"])
    mid_e = 0.5 * (truth["y2"] + truth["y3"])
    hdg = formation_heading(truth)
    along = (truth["x1"] - mid_n) * np.cos(hdg) + (truth["y1"] - mid_e) * np.sin(hdg)
    return along < 0.0


def formation_bounds(criteria: Criteria) -> tuple[float, float]:
    """The |eps|, |delta| bounds [m] of "in formation": the criteria's ``eps_max`` and
    ``delta_max`` where the mission sets them, else ``converge_tol``."""
    tol = criteria.converge_tol
    return (criteria.eps_max if criteria.eps_max is not None else tol,
            criteria.delta_max if criteria.delta_max is not None else tol)


def in_formation(truth: np.ndarray, d: float, criteria: Criteria, slot: Slot | None = None
                 ) -> np.ndarray:
    """Per row: the follower holds its place, |eps| and |delta| within
    :func:`formation_bounds` and behind the leaders (:func:`behind_leaders`)."""
    eps, delta = true_errors(truth, d, slot)
    eps_tol, delta_tol = formation_bounds(criteria)
    return (np.abs(eps) <= eps_tol) & (np.abs(delta) <= delta_tol) & behind_leaders(truth)


def compute_metrics(
    truth: np.ndarray, d: float, settle_time: float, criteria: Criteria,
    slot: Slot | None = None,
) -> dict[str, float | bool]:
    """Formation metrics [m] from ground truth over the rows at or after ``settle_time`` [s].

    ``following_fraction`` is the fraction of those rows :func:`in_formation` (rows are
    equally spaced in time, so it is a fraction of the time); ``following`` is that fraction
    reaching ``criteria.following_fraction_min``. ``slot``: the follower's (None: the paper's).
    """
    eps, delta = true_errors(truth, d, slot)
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
    following_fraction = float(np.mean(in_formation(truth[after], d, criteria, slot)))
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


def estimator_errors(
    estimates: np.ndarray, truth: np.ndarray, settle_time: float
) -> dict[str, float]:
    """How well the follower knew its situation: rms over the estimate rows at or after
    ``settle_time`` [s] of ``z2_hat - z2``, ``z3_hat - z3`` [m] (``z2_err_rms``,
    ``z3_err_rms``) and of ``psi_f_hat`` minus :func:`formation_heading`, wrapped to
    [-pi, pi) (``psi_f_err_rms_deg``, degrees). The truth is interpolated to the estimates'
    times (the same frames in ``simulate``). nan where an estimate is nan after settling
    (never had ranges) or no estimate row is after it."""
    names = ("z2_err_rms", "z3_err_rms", "psi_f_err_rms_deg")
    est = estimates[estimates["t"] >= settle_time]
    if len(est) == 0 or len(truth) == 0:
        return dict.fromkeys(names, math.nan)
    t, tt = est["t"], truth["t"]
    z2, z3 = true_ranges(truth)
    e2 = est["z2_hat"] - np.interp(t, tt, z2)
    e3 = est["z3_hat"] - np.interp(t, tt, z3)
    psi_f = np.interp(t, tt, np.unwrap(formation_heading(truth)))
    ep = (est["psi_f_hat"] - psi_f + np.pi) % (2.0 * np.pi) - np.pi
    rms = [float(np.sqrt(np.mean(e**2))) for e in (e2, e3, ep)]
    return dict(zip(names, (rms[0], rms[1], math.degrees(rms[2])), strict=True))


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


def record_verdict(metrics: dict, mission: Mission) -> list[str]:
    """Write the run's verdict into ``metrics`` (``seed``, ``mission``, ``passed``,
    ``failed_criteria``, as ``metrics.json`` keeps them) and return the failed criteria
    (:func:`check_criteria`; empty: the mission passed). A fleet's metrics (``followers``):
    each follower's criteria (its own ``passed``, ``failed_criteria``, named in the
    run's). Every run with the closest approaches (one follower or a fleet): the closest
    approach of any two vehicles at least ``[fleet.bounds] min_separation``."""
    metrics["seed"] = mission.seed
    metrics["mission"] = mission.name
    fleet = metrics.get("followers")
    if fleet is None:
        failed = check_criteria(metrics, mission.criteria)
    else:  # a fleet: every follower passes, and no two vehicles came too close
        failed = []
        for sysid, fm in fleet.items():
            mine = check_criteria(fm, mission.criteria)
            fm["passed"], fm["failed_criteria"] = not mine, mine
            failed += [f"follower {sysid}: {f}" for f in mine]
    sep = mission.fleet.bounds.min_separation
    closest = metrics.get("closest_approach_min")
    if closest is not None and not closest >= sep:
        failed.append(f"closest approach {closest:.2f} m < fleet.bounds.min_separation "
                      f"= {sep:g} m")
    metrics["passed"] = not failed
    metrics["failed_criteria"] = failed
    return failed


def summarize(values: Sequence[float]) -> dict[str, float]:
    """Smallest, mean and largest of ``values`` (same unit as the values)."""
    a = np.asarray(values, dtype=float)
    return {"min": float(a.min()), "mean": float(a.mean()), "max": float(a.max())}
