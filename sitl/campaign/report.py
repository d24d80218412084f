"""The tables of a campaign: ``runs.csv`` (one row per run) and ``summary.md`` (one row per
parameter set).

``runs.csv`` columns: ``run_id``, each swept key (dotted, in ``--set`` order), ``seed``,
``status`` (:data:`STATUS_PASSED`, :data:`STATUS_FAILED` its criteria, :data:`STATUS_ERROR`
could not run), ``error`` (one line, for ``error``), then every key of the runs'
``metrics.json`` in sorted order (empty for a run without metrics). Floats are written with
``repr`` (exact), booleans as ``true``/``false``, ``failed_criteria`` joined by ``"; "``;
a fleet's nested tables (``followers``, ``closest_approach``: per follower, per pair) are
left to its ``metrics.json``, its worst follower's values (``eps_rms_worst``, ..) and
``closest_approach_min`` are columns. Only :data:`WALL_TIME_COLUMNS` differ between two
campaigns of the same runs.

``summary.md``: per parameter set, the seeds that ran, the pass rate, and the mean and
worst over the seeds of each of :data:`MAIN_METRICS` (metres after the settle time, from
ground truth; ``following_fraction`` is a fraction of that time, its worst the smallest).
A fleet's run counts with its worst follower (``<metric>_worst``), and campaigns with a
fleet get ``closest_approach_min`` [m, the whole run] too (its worst the smallest).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from sitl.campaign.grid import Param, RunPoint, Scalar, format_value, seeds_text
from sitl.results.metrics import summarize

STATUS_PASSED, STATUS_FAILED, STATUS_ERROR = "passed", "failed", "error"
MAIN_METRICS = ("eps_rms", "eps_max", "delta_p95", "delta_max", "following_fraction")
FLEET_METRICS = ("closest_approach_min",)
"""Main metrics of a campaign that holds a fleet's runs."""
HIGHER_IS_BETTER = frozenset({"following_fraction", "closest_approach_min"})
UNITS = {"following_fraction": "-"}
"""Units of the main metrics that are not metres."""
WALL_TIME_COLUMNS = ("wall_seconds", "real_time_factor")
"""The columns of ``runs.csv`` that depend on the machine, not on the run."""
RUNS_CSV = "runs.csv"
SUMMARY_MD = "summary.md"
LEAD_COLUMNS = ("run_id", "seed", "status", "error")


@dataclass
class RunRecord:
    """One run of a campaign: its point, status, error and ``metrics.json`` contents;
    ``reused`` when its folder came from an earlier invocation."""

    point: RunPoint
    status: str
    error: str = ""
    metrics: dict = field(default_factory=dict)
    reused: bool = False


def worst_of(metric: str, values: Sequence[float]) -> float:
    """The worst of ``values`` of ``metric``: the largest error, the smallest fraction."""
    s = summarize(values)
    return s["min"] if metric in HIGHER_IS_BETTER else s["max"]


def mean_and_worst(metric: str, records: Sequence[RunRecord]) -> tuple[float, float] | None:
    """Mean and worst of ``metric`` over the records that have it (None: none has); a
    fleet's record gives its worst follower's (``<metric>_worst``)."""
    vals = [float(r.metrics.get(f"{metric}_worst", r.metrics.get(metric)))
            for r in records if metric in r.metrics]
    if not vals:
        return None
    return summarize(vals)["mean"], worst_of(metric, vals)


def by_case(records: Sequence[RunRecord]) -> dict[tuple[tuple[str, Scalar], ...],
                                                   list[RunRecord]]:
    """The records grouped by parameter set (the point without its seed), in grid order."""
    groups: dict[tuple[tuple[str, Scalar], ...], list[RunRecord]] = {}
    for r in records:
        groups.setdefault(r.point.params, []).append(r)
    return groups


def _cell(v: object) -> str:
    if isinstance(v, list):
        return "; ".join(map(str, v))
    if v is None:
        return ""
    return format_value(v) if isinstance(v, bool | int | float) else str(v)


def metric_columns(records: Sequence[RunRecord]) -> list[str]:
    """Every key of the runs' metrics, sorted, without those ``runs.csv`` leads with."""
    keys = {k for r in records for k, v in r.metrics.items() if not isinstance(v, dict)}
    return sorted(keys - set(LEAD_COLUMNS))


def write_runs_csv(path: Path, params: Sequence[Param], records: Sequence[RunRecord]) -> None:
    """``runs.csv``, one row per record (see the module docstring)."""
    metrics = metric_columns(records)
    keys = [p.key for p in params]
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["run_id", *keys, "seed", "status", "error", *metrics])
        for r in records:
            vals = dict(r.point.params)
            w.writerow([r.point.run_id, *(format_value(vals[k]) for k in keys), r.point.seed,
                        r.status, r.error, *(_cell(r.metrics.get(m)) for m in metrics)])


def read_runs_csv(path: Path, drop: Sequence[str] = WALL_TIME_COLUMNS) -> list[dict[str, str]]:
    """The rows of a ``runs.csv`` as dicts of text, without the columns ``drop`` (by
    default the wall-time ones, so two campaigns of the same runs compare equal)."""
    with path.open(newline="", encoding="utf-8") as f:
        return [{k: v for k, v in row.items() if k not in drop} for row in csv.DictReader(f)]


def _num(x: float) -> str:
    return "nan" if math.isnan(x) else f"{x:.3g}" if abs(x) >= 100 else f"{x:.3f}"


def write_summary(path: Path, title: str, params: Sequence[Param], n_seeds: int,
                  records: Sequence[RunRecord]) -> None:
    """``summary.md`` (see the module docstring); ``title`` heads it (mission and file)."""
    n = {s: sum(r.status == s for r in records)
         for s in (STATUS_PASSED, STATUS_FAILED, STATUS_ERROR)}
    lines = [
        f"# Sweep: {title}", "",
        f"{len(records)} runs: {n[STATUS_PASSED]} passed, {n[STATUS_FAILED]} failed their "
        f"criteria, {n[STATUS_ERROR]} could not run; "
        f"{sum(r.reused for r in records)} taken from an earlier invocation.", "",
        "Swept: " + ("; ".join(f"`{p.key}` = " + ", ".join(map(format_value, p.values))
                               for p in params) or "nothing")
        + f"; seeds {seeds_text(n_seeds)} for each parameter set.", "",
        "Metres from ground truth after the mission's settle time; mean and worst over the "
        "seeds that ran (worst: the largest; for following_fraction, the share of the time "
        "in formation, the smallest).", "",
    ]
    head = [p.key for p in params] + ["seeds run", "passed"]
    fleet = any(FLEET_METRICS[0] in r.metrics for r in records)
    main = MAIN_METRICS + (FLEET_METRICS if fleet else ())
    for m in main:
        head += [f"{m} mean", f"{m} worst"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for case, recs in by_case(records).items():
        ran = [r for r in recs if r.metrics]
        row = [format_value(v) for _, v in case]
        row += [f"{len(ran)}/{len(recs)}",
                f"{sum(r.status == STATUS_PASSED for r in recs)}/{len(recs)}"]
        for m in main:
            mw = mean_and_worst(m, ran)
            row += [_num(mw[0]), _num(mw[1])] if mw else ["-", "-"]
        lines.append("| " + " | ".join(row) + " |")
    bad = [r for r in records if r.status != STATUS_PASSED]
    if bad:
        lines += ["", "## Runs that did not pass", ""]
        for r in bad:
            why = r.error if r.status == STATUS_ERROR else "; ".join(
                r.metrics.get("failed_criteria", []))
            lines.append(f"- `{r.point.run_id}` ({r.status}): {why}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
