"""Scoring a fleet's run (issue 19): each follower against its own slot, and how close any
two vehicles came.

A fleet's tables carry a ``follower`` column (its system id) in front of the estimates
and the range log (:data:`FOLLOWER_COLUMN`); a one-follower run has none, its files are
those of before. Each follower is scored by the one-follower functions
(:func:`~sitl.results.scoring.score`) on a *paper view* of the truth: its columns renamed
``x1, y1, psi1, u1, z1`` and the leaders' ``x2 ..`` (port) and ``x3 ..`` (starboard), with
its slot's ranges for eps and delta.

Closest approach: per pair of vehicles ``"a-b"`` (the truth's order: followers, then the
leaders), the smallest true horizontal distance [m] over the whole run (from t = 0) and
after the settle time, and the 3-D one (the followers' depths, the leaders at the surface)
when a follower dived.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

FOLLOWER_COLUMN = "follower"
"""The column that names the follower of a row of a fleet's estimates and range log."""

WORST_OF = {"eps_rms": max, "eps_max": max, "delta_p95": max, "delta_max": max,
            "following_fraction": min,
            "update_period_worst": max}
"""Per-follower metrics whose worst over the fleet is kept at the top (``<key>_worst``)."""


def paper_view(truth: np.ndarray, follower: int, leaders: tuple[int, int]) -> np.ndarray:
    """``truth`` with ``follower`` as vehicle 1 (``z1`` its depth) and ``leaders`` (port,
    starboard) as 2 and 3: what the one-follower scoring reads."""
    names: dict[str, str] = {"t": "t"}
    for new, old in ((1, follower), (2, leaders[0]), (3, leaders[1])):
        for k in ("x", "y", "psi", "u"):
            names[f"{k}{new}"] = f"{k}{old}"
    names["z1"] = f"z{follower}"
    out = np.zeros(len(truth), dtype=[(n, "f8") for n in names])
    for new, old in names.items():
        out[new] = truth[old]
    return out


def paper_ranges(ranges: np.ndarray, leaders: tuple[int, int]) -> np.ndarray:
    """A copy of a follower's range log with its ``leader`` column in the paper's ids, as
    :func:`paper_view` names them: ``leaders`` (port, starboard) become 2 and 3."""
    out = ranges.copy()
    for new, old in zip((2, 3), leaders, strict=True):
        out["leader"][ranges["leader"] == old] = new
    return out


def paper_result(res, follower: int, leaders: tuple[int, int],
                 estimates: np.ndarray | None = None, ranges: np.ndarray | None = None):
    """``res`` (a :class:`~sitl.results.scoring.RunResult`) as the one-follower figures
    read it: its truth as :func:`paper_view`, the range log (``ranges``, default
    ``res.ranges``) as :func:`paper_ranges`, ``estimates`` (default ``res.estimates``)
    and the headings unchanged."""
    est = res.estimates if estimates is None else estimates
    rng = res.ranges if ranges is None else ranges
    return type(res)(paper_view(res.truth, follower, leaders), est,
                     paper_ranges(rng, leaders), res.headings)


def with_follower(table: np.ndarray, follower: int) -> np.ndarray:
    """``table`` with a leading :data:`FOLLOWER_COLUMN` of ``follower``."""
    names = table.dtype.names or ()
    out = np.zeros(len(table), dtype=[(FOLLOWER_COLUMN, "f8"), *((n, "f8") for n in names)])
    out[FOLLOWER_COLUMN] = follower
    for n in names:
        out[n] = table[n]
    return out


def rows_of(table: np.ndarray, follower: int) -> np.ndarray:
    """The rows of ``follower`` in a fleet's table, without the follower column."""
    names = [n for n in table.dtype.names or () if n != FOLLOWER_COLUMN]
    sel = table[table[FOLLOWER_COLUMN] == follower]
    out = np.zeros(len(sel), dtype=[(n, "f8") for n in names])
    for n in names:
        out[n] = sel[n]
    return out


def closest_approach(truth: np.ndarray, followers: tuple[int, ...], leaders: tuple[int, ...],
                     settle_time: float) -> dict:
    """``closest_approach`` {pair: m} and ``closest_approach_min`` over the run,
    ``closest_approach_settled`` and ``closest_approach_min_settled`` after
    ``settle_time`` [s]; with a dive, the same with ``_3d`` (module docstring)."""
    ids = (*followers, *leaders)
    after = truth["t"] >= settle_time
    zero = np.zeros(len(truth))
    z = {i: truth[f"z{i}"] if i in followers else zero for i in ids}
    dived = any(bool(np.nanmax(z[i]) > 0.0) for i in followers) if len(truth) else False
    out: dict = {}
    kinds = [("", False)] + ([("_3d", True)] if dived else [])
    for suffix, three_d in kinds:
        whole, settled = {}, {}
        for a, b in itertools.combinations(ids, 2):
            dist = np.hypot(truth[f"x{a}"] - truth[f"x{b}"], truth[f"y{a}"] - truth[f"y{b}"])
            if three_d:
                dist = np.hypot(dist, z[a] - z[b])
            key = f"{a}-{b}"
            whole[key] = float(np.min(dist)) if len(dist) else math.nan
            settled[key] = float(np.min(dist[after])) if after.any() else math.nan
        out[f"closest_approach{suffix}"] = whole
        out[f"closest_approach{suffix}_settled"] = settled
        out[f"closest_approach{suffix}_min"] = min(whole.values())
        out[f"closest_approach{suffix}_min_settled"] = min(settled.values())
    return out


def fleet_metrics(per_follower: dict[int, dict], closest: dict, shared: dict) -> dict:
    """A fleet's ``metrics.json``: the first follower's metrics at the top (the keys of a
    one-follower run), ``followers`` {id: its metrics}, the worst of :data:`WORST_OF`
    over the fleet (``<key>_worst``), the closest approaches and the shell's ``shared``
    counters (the channel's, the radio's)."""
    first = next(iter(per_follower.values()))
    out = {**first, **shared, **closest}
    out["followers"] = {str(i): m for i, m in per_follower.items()}
    for key, pick in WORST_OF.items():
        out[f"{key}_worst"] = pick(m[key] for m in per_follower.values())
    return out


def track_gap(a: np.ndarray, b: np.ndarray, sysid: int) -> float:
    """Largest horizontal distance [m] between vehicle ``sysid``'s true positions in truth
    tables ``a`` and ``b`` (two shells' runs of one mission) at the times both have
    (rounded to the ms); nan when they share none."""
    _, ia, ib = np.intersect1d(np.round(a["t"], 3), np.round(b["t"], 3), return_indices=True)
    if not len(ia):
        return math.nan
    return float(np.max(np.hypot(a[f"x{sysid}"][ia] - b[f"x{sysid}"][ib],
                                 a[f"y{sysid}"][ia] - b[f"y{sysid}"][ib])))
