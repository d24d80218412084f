"""The one scoring function of a run and the tables it reads, shared by both shells."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from medusa_onboard.roles.follower_telemetry import RANGE_LOG_COLUMNS
from medusa_onboard.roles.plan import Transducers
from sitl.mission import LoadedMission
from sitl.physics.channel import OutlierLeg
from sitl.results.depth_scores import depth_error, dived
from sitl.results.metrics import Slot, compute_metrics, estimator_errors

PAPER_IDS = (1, (2, 3))
"""(follower, (port, starboard leaders)) of a truth log in the paper's columns (``x1``,
``x2``, ``x3``): what the one-follower functions below read by default (a fleet's are
scored on :func:`sitl.results.fleet.paper_view`)."""

RANGE_COLUMNS = [*RANGE_LOG_COLUMNS[:4], "true_range", "true_horizontal", *RANGE_LOG_COLUMNS[4:],
                 "outlier"]
"""Columns of ``ranges.csv`` in a run folder: the follower's range log plus what only the
world knows (:data:`TRUTH_RANGE_COLUMNS`)."""
TRUTH_RANGE_COLUMNS = ("true_range", "true_horizontal", "outlier")
"""Range-log columns from ground truth: the true (slant) range between the transducers and
the true horizontal distance at the exchange midpoint [m] (:func:`fill_true_ranges`) and
whether the channel lengthened the exchange by multipath
(1/0, nan where the shell cannot tell; :func:`mark_outliers`)."""


@dataclass
class RunResult:
    """The tables of a run, either shell: ground truth, the follower's estimates and range
    log, the piggybacked headings, the vehicles' mode transitions (rows (t [s], sysid, mode,
    reason) in time order, each vehicle's first row its initial mode:
    :data:`sitl.results.outputs.MODE_COLUMNS`) and the metrics."""

    truth: np.ndarray
    estimates: np.ndarray
    ranges: np.ndarray
    headings: list[tuple[float, int, float]]  # (t, leader, piggybacked heading [rad])
    metrics: dict = field(default_factory=dict)
    modes: list[tuple[float, int, str, str]] = field(default_factory=list)


def as_table(rows: list[tuple], columns: list[str]) -> np.ndarray:
    dtype = [(c, "f8") for c in columns]
    return np.array(rows, dtype=dtype) if rows else np.zeros(0, dtype=dtype)


def fill_true_ranges(ranges: np.ndarray, truth: np.ndarray,
                     transducers: Transducers | None = None,
                     ids: tuple[int, tuple[int, int]] = PAPER_IDS) -> None:
    """True slant range and horizontal distance at each measurement's midpoint time,
    interpolated from the truth log. The vertical offset between the transducers is the
    follower's depth ``z1`` plus ``transducers.follower`` minus ``transducers.leaders``
    (``[transducers]``, its defaults 0 when None; a truth log without ``z1``: depth 0);
    where it is 0 the range is the horizontal distance itself (the 2-D arithmetic).
    ``ids``: (the follower, its leaders) whose columns the truth has."""
    tr = transducers if transducers is not None else Transducers()
    f_off, l_depth = tr.follower, tr.leaders
    f, leaders = ids
    zf = f"z{f}"
    z1 = truth[zf] if zf in (truth.dtype.names or ()) else np.zeros(len(truth))
    if len(z1) and np.isnan(z1).all():
        z1 = np.zeros(len(truth))
    for leader in leaders:
        sel = ranges["leader"] == leader
        if not sel.any():
            continue
        tm = ranges["t_mid"][sel]
        dn = np.interp(tm, truth["t"], truth[f"x{leader}"] - truth[f"x{f}"])
        de = np.interp(tm, truth["t"], truth[f"y{leader}"] - truth[f"y{f}"])
        dz = np.interp(tm, truth["t"], z1) + f_off - l_depth
        h = np.hypot(dn, de)
        ranges["true_horizontal"][sel] = h
        ranges["true_range"][sel] = np.where(dz == 0.0, h, np.hypot(h, dz))


def mark_outliers(
    ranges: np.ndarray, legs: Iterable[OutlierLeg] | None, reply_timeout: float,
    ids: tuple[int, tuple[int, int]] = PAPER_IDS,
) -> None:
    """Fill ``ranges["outlier"]``: 1 for an exchange the channel lengthened, else 0; nan
    everywhere when ``legs`` is None (the channel's record is not available).

    An exchange with leader L (ping sent at ``t_tx``, reply received at ``t_rx <= t_tx +
    reply_timeout``, dated ``t_mid = (t_tx + t_rx)/2``) is an outlier when its ping was
    delayed at L (a leg 1 -> L sent at ``t_tx``: ``t_mid`` in ``[t_start, t_start +
    reply_timeout/2]``) or its reply was delayed at the follower (a leg L -> 1 received at
    ``t_rx``: ``t_mid`` in ``[t_rx_start - reply_timeout/2, t_rx_start]``). Exchanges with
    one leader are a TDMA cycle apart (at least one slot >= reply_timeout), so a leg
    matches at most one range; legs of frames that were then lost match none. ``ids``:
    (the follower whose range log this is, its leaders).
    """
    follower, leaders = ids
    if legs is None:
        ranges["outlier"] = math.nan
        return
    flag = np.zeros(len(ranges), dtype=bool)
    half = 0.5 * reply_timeout
    tol = 1e-6  # rounding of the logged times [s]
    for leg in legs:
        if leg.src == follower and leg.dst in leaders:
            leader, lo, hi = leg.dst, leg.t_start, leg.t_start + half
        elif leg.dst == follower and leg.src in leaders:
            leader, lo, hi = leg.src, leg.t_rx_start - half, leg.t_rx_start
        else:
            continue  # a leader's reply heard by the other leader
        tm = ranges["t_mid"]
        flag |= (ranges["leader"] == leader) & (tm >= lo - tol) & (tm <= hi + tol)
    ranges["outlier"] = flag.astype(float)


def gate_counts(ranges: np.ndarray) -> dict[str, float]:
    """``outliers_total`` (ranges the channel lengthened), ``outliers_accepted`` (of those,
    accepted by the follower's outlier filter or estimator gate) and
    ``true_ranges_rejected`` (ranges not lengthened but rejected); nan when the range log
    has no outlier flags (:func:`mark_outliers` without the channel's record)."""
    out, acc = ranges["outlier"], ranges["accepted"]
    if np.isnan(out).any():
        return dict.fromkeys(("outliers_total", "outliers_accepted", "true_ranges_rejected"),
                             math.nan)
    return {
        "outliers_total": int(np.sum(out == 1)),
        "outliers_accepted": int(np.sum((out == 1) & (acc == 1))),
        "true_ranges_rejected": int(np.sum((out == 0) & (acc == 0))),
    }


def update_periods(ranges: np.ndarray) -> dict[str, float]:
    """``update_period_mean`` and ``update_period_worst`` [s]: per leader the mean time
    between two ranges of it in the follower's range log (one-way and two-way alike,
    accepted or not), their mean and the worst (longest) over the leaders; nan without
    two ranges of a leader."""
    periods = []
    for leader in np.unique(ranges["leader"]):
        t = np.sort(ranges["t"][ranges["leader"] == leader])
        if len(t) > 1:
            periods.append(float(np.mean(np.diff(t))))
    if not periods:
        return {"update_period_mean": math.nan, "update_period_worst": math.nan}
    return {"update_period_mean": float(np.mean(periods)),
            "update_period_worst": max(periods)}


def score(res: RunResult, lm: LoadedMission, wall: float, slot: Slot | None = None,
          **counters: float) -> dict:
    """The metrics of a run, the same for both shells: formation errors from ground truth,
    the follower's estimation errors (:func:`~sitl.results.metrics.estimator_errors`),
    range statistics from the follower's range log (with :func:`gate_counts` when it has
    the outlier flags), plus the shell's own ``counters``; ``slot``: the follower's desired
    ranges (None: the paper's (d, d))."""
    m = lm.mission
    out = compute_metrics(res.truth, m.formation.d, m.settle_time, m.criteria, slot)
    out.update(estimator_errors(res.estimates, res.truth, m.settle_time))
    r = res.ranges
    out.update(gate_counts(r))
    out.update(update_periods(r))
    sim_s = float(res.truth["t"][-1])
    out.update(
        ranges_ok=len(r),
        ranges_rejected=int(np.sum(r["accepted"] == 0)),  # by the outlier filter or gate
        range_latency_mean=float(np.mean(r["t"] - r["t_mid"])) if len(r) else math.nan,
        range_error_rms=float(np.sqrt(np.mean((r["range"] - r["true_range"]) ** 2)))
        if len(r) else math.nan,
        sim_seconds=sim_s,
        wall_seconds=wall,
        real_time_factor=sim_s / wall if wall > 0 else math.inf,
        **counters,
    )
    if dived(res.truth) and "depth_ref" in (res.estimates.dtype.names or ()):
        out.update(depth_error(res.truth, res.estimates))  # the depth plan's tracking
    return out
