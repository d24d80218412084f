"""A fleet's ``metrics.json`` from its followers' tables, the same for both shells.

``simulate`` and ``run`` each gather, per follower, its estimates and range log (true
ranges and outlier flags filled in) and its own ranging counters; :func:`score_fleet`
scores each follower on its slot (:func:`~sitl.results.fleet.paper_view`), adds the
closest approaches and the shell's shared counters (:func:`~sitl.results.fleet.fleet_metrics`);
:func:`score_one` is a single follower's (the paper's layout, flat), with the closest
approaches of its three vehicles too.
:func:`fleet_tables` is the run folder's layout of a fleet: one ``estimates.csv`` and one
``ranges.csv`` with a ``follower`` column in front.
"""

from __future__ import annotations

import numpy as np

from sitl.mission import LoadedMission
from sitl.results.fleet import closest_approach, fleet_metrics, paper_view, with_follower
from sitl.results.scoring import RunResult, score


def score_fleet(truth: np.ndarray, per: dict[int, RunResult], lm: LoadedMission, wall: float,
                counters: dict[int, dict], shared: dict) -> dict:
    """The fleet's metrics: follower ``i`` of ``per`` (its estimates, range log and
    headings; ``truth`` the whole fleet's) scored on its slot with ``counters[i]`` and its
    slot's name (``slot``), the closest approaches of the plan's vehicles and ``shared``
    (the run's counters). ValueError / IndexError as :func:`score` (no truth past the
    settle time)."""
    plan = lm.plan
    scored = {}
    for i, r in per.items():
        scored[i] = _on_slot(truth, i, r, lm, wall, **counters[i])
        scored[i]["slot"] = plan.slots[i].name
    return fleet_metrics(scored, _closest(truth, lm), shared)


def score_one(truth: np.ndarray, sysid: int, r: RunResult, lm: LoadedMission, wall: float,
              **counters: float) -> dict:
    """The metrics of a run with one follower, ``sysid`` (``r`` its estimates, range log
    and headings; ``truth`` the run's): its scores on its slot, flat as the paper's, and
    the closest approach of every pair of its vehicles (``closest_approach``,
    ``closest_approach_min``, ...: :func:`~sitl.results.fleet.closest_approach`).
    ValueError / IndexError as :func:`score`."""
    return {**_on_slot(truth, sysid, r, lm, wall, **counters), **_closest(truth, lm)}


def _on_slot(truth: np.ndarray, sysid: int, r: RunResult, lm: LoadedMission, wall: float,
             **counters: float) -> dict:
    """Follower ``sysid`` scored on its slot (:func:`score` on the paper's ids)."""
    plan = lm.plan
    view = RunResult(paper_view(truth, sysid, plan.leader_ids), r.estimates, r.ranges,
                     r.headings)
    return score(view, lm, wall, plan.followers[sysid].slot, **counters)


def _closest(truth: np.ndarray, lm: LoadedMission) -> dict:
    """The closest approaches of the plan's vehicles (:func:`closest_approach`)."""
    plan = lm.plan
    return closest_approach(truth, plan.follower_ids, plan.leader_ids, lm.mission.settle_time)


def fleet_tables(per: dict[int, RunResult]) -> tuple[np.ndarray, np.ndarray]:
    """(estimates, ranges) of the whole fleet: each follower's rows in the fleet's order,
    a leading ``follower`` column naming it."""
    return (np.concatenate([with_follower(r.estimates, i) for i, r in per.items()]),
            np.concatenate([with_follower(r.ranges, i) for i, r in per.items()]))
