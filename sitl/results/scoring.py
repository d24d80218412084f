"""The one scoring function of a run and the tables it reads, shared by both shells."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from medusa_onboard.roles.follower import RANGE_LOG_COLUMNS
from sitl.mission import LoadedMission
from sitl.results.metrics import compute_metrics
from sitl.world import LEADERS

RANGE_COLUMNS = [*RANGE_LOG_COLUMNS[:4], "true_range", *RANGE_LOG_COLUMNS[4:]]


@dataclass
class RunResult:
    truth: np.ndarray
    estimates: np.ndarray
    ranges: np.ndarray
    headings: list[tuple[float, int, float]]  # (t, leader, piggybacked heading [rad])
    metrics: dict = field(default_factory=dict)


def as_table(rows: list[tuple], columns: list[str]) -> np.ndarray:
    dtype = [(c, "f8") for c in columns]
    return np.array(rows, dtype=dtype) if rows else np.zeros(0, dtype=dtype)


def fill_true_ranges(ranges: np.ndarray, truth: np.ndarray) -> None:
    """True range at each measurement's midpoint time, interpolated from the truth log."""
    for leader in LEADERS:
        sel = ranges["leader"] == leader
        if not sel.any():
            continue
        tm = ranges["t_mid"][sel]
        dn = np.interp(tm, truth["t"], truth[f"x{leader}"] - truth["x1"])
        de = np.interp(tm, truth["t"], truth[f"y{leader}"] - truth["y1"])
        ranges["true_range"][sel] = np.hypot(dn, de)



def score(res: RunResult, lm: LoadedMission, wall: float, **counters: float) -> dict:
    """The metrics of a run, the same for both shells: formation errors from ground truth,
    range statistics from the follower's range log, plus the shell's own ``counters``."""
    m = lm.mission
    out = compute_metrics(res.truth, m.formation.d, m.settle_time, m.criteria)
    r = res.ranges
    sim_s = float(res.truth["t"][-1])
    out.update(
        ranges_ok=len(r),
        outliers_rejected=int(np.sum(r["accepted"] == 0)),
        range_latency_mean=float(np.mean(r["t"] - r["t_mid"])) if len(r) else math.nan,
        range_error_rms=float(np.sqrt(np.mean((r["range"] - r["true_range"]) ** 2)))
        if len(r) else math.nan,
        sim_seconds=sim_s,
        wall_seconds=wall,
        real_time_factor=sim_s / wall if wall > 0 else math.inf,
        **counters,
    )
    return out
