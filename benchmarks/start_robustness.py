"""The follower's start, from ground truth: the three hard starts of issue 16 and the
ordinary one, with the robust start (the default) and without it (the goal prior, ungated
first ranges: ``follower.core.robust_start.enabled = false``).

    python benchmarks/start_robustness.py [--seeds 5] [--tol 2.5] [--no-before]

One in-process run per (start case, seed) (:func:`sitl.simulate.simulate_mission`), scored
by :func:`sitl.results.start_scores.start_score`. Per case and variant, a table row:
seeds run; converged (behind the leaders' baseline at the end with |eps|, |delta| within
``tol`` from some time to the end); the time to converge (that time [s]: median and
worst); the closest approach to a leader (least true distance over the run and seeds
[m]); the largest |eps| or |delta| after the mission's settle time [m] (worst seed); and
the runs that reported in_formation while the truth was in front of the baseline or more
than ``2 tol`` off (``wrong IF``).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl.mission import load_mission  # noqa: E402
from sitl.results.start_scores import StartScore, start_score  # noqa: E402
from sitl.simulate import Simulation  # noqa: E402

CASES = ("paper_lawnmower_improved", "start_ahead", "start_beside", "start_far")
OFF = {"follower": {"core": {"robust_start": {"enabled": False}}}}


def one(case: str, seed: int, robust: bool, tol: float) -> StartScore:
    lm = load_mission(ROOT / "configs" / "missions" / f"{case}.toml", seed=seed,
                      overrides=None if robust else OFF)
    res = Simulation(lm).run()
    m = lm.mission
    return start_score(res, m.formation.d, m.settle_time, tol)


def row(case: str, variant: str, scores: list[StartScore]) -> str:
    conv = [s for s in scores if s.behind_at_end and math.isfinite(s.t_settled)]
    times = [s.t_settled for s in conv]
    t_med = f"{statistics.median(times):.0f}" if times else "-"
    t_max = f"{max(times):.0f}" if len(conv) == len(scores) else "never"
    closest = min(s.closest for s in scores)
    err = max(s.max_error_after_settle for s in scores)
    wrong = sum(s.wrong_in_formation for s in scores)
    return (f"| {case} | {variant} | {len(scores)} | {len(conv)}/{len(scores)} | {t_med} | "
            f"{t_max} | {closest:.1f} | {err:.2f} | {wrong} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=5, help="seeds 1..N of each case")
    ap.add_argument("--tol", type=float, default=2.5, help="converged within this [m]")
    ap.add_argument("--no-before", action="store_true", help="only the robust start")
    args = ap.parse_args()
    variants = [("robust", True)] + ([] if args.no_before else [("goal prior", False)])
    print(f"python {platform.python_version()}, {platform.machine()}, "
          f"{os.cpu_count()} cpus; seeds 1..{args.seeds}, tol {args.tol} m")
    print()
    print("| start | estimator start | seeds | converged | t conv median [s] | "
          "t conv worst [s] | closest [m] | max err after settle [m] | wrong IF |")
    print("|---|---|---|---|---|---|---|---|---|")
    for case in CASES:
        for name, robust in variants:
            scores = [one(case, s, robust, args.tol) for s in range(1, args.seeds + 1)]
            print(row(case, name, scores), flush=True)


if __name__ == "__main__":
    main()
