"""Reading a multi-process run's folder back and scoring it as ``simulate`` does.

The world writes ``truth.csv`` and ``world.json``; each follower's daemon its tables in
``logs/`` (``estimates.csv`` / ``ranges.csv`` for the fleet's first follower,
``estimates_<id>.csv`` / ``ranges_<id>.csv`` for the others:
:mod:`medusa_onboard.roles.log_names`); each daemon its ``NAME.modes.csv``.

One follower: its tables become the run's ``estimates.csv`` / ``ranges.csv`` and it is
scored on its slot, the files and metrics of before the fleet. A fleet: every follower is
scored on its slot by :func:`sitl.results.fleet_scores.score_fleet` (``simulate``'s
function: ``followers {id: ...}``, ``*_worst``, ``closest_approach*``), and the run's
tables are the fleet's layout of ``simulate``, one ``estimates.csv`` and one
``ranges.csv`` with a ``follower`` column (the daemons' own files stay in ``logs/``).

Per follower, the counters a run knows: ``ranges_requested`` (its pings the world put on
the channel, ``world.json`` ``pings_sent_by_follower``), ``ranges_timeout`` (those pings
minus its ranges); shared: ``late_transmissions``, ``radio_sent``, ``radio_lost``.
``simulate``'s ``replies_stale`` and ``frames_dropped`` are the cores' own counters, which
a run does not collect (as with one follower).

Works on the folder of a run that died: missing files are empty tables, a missing
``world.json`` leaves its counters nan and the outlier flags unknown, and a run that did
not last past the settle time keeps the metrics it has (``sim_seconds``,
``wall_seconds``, ``scoring_error``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from medusa_onboard.roles.follower_telemetry import ESTIMATE_COLUMNS
from medusa_onboard.roles.log_names import follower_table
from sitl.mission import LoadedMission
from sitl.multiprocess.tables import read_modes, read_table
from sitl.multiprocess.vehicles import follower_ids, truth_columns
from sitl.physics.channel import OutlierLeg
from sitl.results.fleet_scores import fleet_tables, score_fleet, score_one
from sitl.results.outputs import time_order
from sitl.results.scoring import (
    RANGE_COLUMNS,
    RunResult,
    fill_true_ranges,
    mark_outliers,
)


def world_info(out: Path) -> dict:
    """``world.json``, or {} when the world did not write it (it was killed)."""
    try:
        return json.loads((out / "world.json").read_text())
    except (OSError, ValueError):
        return {}


def merged_modes(logs: Path, names: list[str]) -> list[tuple[float, int, str, str]]:
    """The daemons' mode transitions (``NAME.modes.csv`` of each vehicle of ``names``,
    absent ones skipped), merged in time order (ties: by sysid, then as written)."""
    rows = []
    for name in names:
        rows += read_modes(logs / f"{name}.modes.csv")
    return time_order(rows)


def follower_result(lm: LoadedMission, out: Path, sysid: int, truth, world: dict) -> RunResult:
    """Follower ``sysid``'s tables from ``out/logs`` (the run's ``truth``): its range log
    with the true ranges and the outlier flags (from ``world``'s ``outlier_legs``, nan
    without them), the leaders' headings it heard."""
    ids = follower_ids(lm)
    est = read_table(out / "logs" / follower_table("estimates", sysid, ids), ESTIMATE_COLUMNS)
    ranges = read_table(out / "logs" / follower_table("ranges", sysid, ids), RANGE_COLUMNS)
    pair = (sysid, lm.plan.leader_ids)  # the follower scored, its leaders
    if len(truth):
        fill_true_ranges(ranges, truth, lm.mission.transducers, pair)
    legs = world.get("outlier_legs")
    mark_outliers(ranges, None if legs is None else [OutlierLeg(**leg) for leg in legs],
                  lm.plan.followers[sysid].ranging.reply_timeout, pair)
    headings = [(r["t"], int(r["leader"]), r["heading"]) for r in ranges
                if r["leader"] == r["leader"]]  # a row without its leader (nan) has none
    return RunResult(truth, est, ranges, headings)


def _counters(pings: float, n_ranges: int) -> dict[str, float]:
    """A follower's ranging counters from its pings sent (nan: unknown) and its ranges."""
    return {"ranges_requested": pings,
            "ranges_timeout": max(0, pings - n_ranges) if not math.isnan(pings) else math.nan}


def collect(lm: LoadedMission, out: Path, wall: float, names: list[str]) -> RunResult:
    """Read what the processes wrote (``names``: the daemons') and score it like
    ``simulate`` does (module docstring)."""
    truth = read_table(out / "truth.csv", truth_columns(lm))
    world = world_info(out)
    ids = follower_ids(lm)
    per = {i: follower_result(lm, out, i, truth, world) for i in ids}
    first = per[ids[0]]
    res = RunResult(truth=truth, estimates=first.estimates, ranges=first.ranges,
                    headings=first.headings, modes=merged_modes(out / "logs", names))
    shared = {k: world.get(k, math.nan)
              for k in ("late_transmissions", "radio_sent", "radio_lost")}
    try:
        if len(ids) == 1:
            pings = world.get("pings_sent", math.nan)
            res.metrics = score_one(truth, ids[0], first, lm, wall,
                                    **_counters(pings, len(first.ranges)), **shared)
        else:
            res.estimates, res.ranges = fleet_tables(per)
            by = world.get("pings_sent_by_follower", {})
            counters = {i: _counters(by.get(str(i), math.nan), len(r.ranges))
                        for i, r in per.items()}
            res.metrics = score_fleet(truth, per, lm, wall, counters, shared)
    except (ValueError, IndexError) as e:  # ended before settling, or no truth at all
        res.metrics = {"sim_seconds": float(truth["t"][-1]) if len(truth) else 0.0,
                       "wall_seconds": wall, "scoring_error": str(e)}
    return res
