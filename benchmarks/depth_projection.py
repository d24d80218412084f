"""Under water: the depth missions with the slant projection on and off, side by side.

    python benchmarks/depth_projection.py [--seeds 20] [--workers 2]

Every (mission, variant, seed) is a full in-process simulation
(:class:`sitl.simulate.Simulation`) scored on ground truth, horizontally, after the
mission's settle time: eps_rms, delta_p95 (means over the seeds), the worst |eps| and
|delta| of any seed, the seeds whose max |eps|, |delta| stay within the issue's bound
(1.5 m, harsh 2.5 m), and the follower's depth error against its plan from 20 s after each
change of the reference (p95, worst seed). "projection off" is the surface assumption:
``follower.core.depth.slant_projection = false``, every slant range taken as horizontal.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl.mission import load_mission  # noqa: E402
from sitl.results.depth_scores import depth_error  # noqa: E402
from sitl.results.metrics import true_errors  # noqa: E402
from sitl.simulate import Simulation  # noqa: E402

MISSIONS = ("depth_5m", "depth_10m", "depth_20m", "depth_profile", "harsh_depth_10m")
BOUND = {"harsh_depth_10m": 2.5}  # |eps|, |delta| bound of the issue [m]; else 1.5
OFF = {"follower": {"core": {"depth": {"slant_projection": False}}}}


def one(job: tuple[str, bool, int]) -> dict[str, float]:
    mission, on, seed = job
    lm = load_mission(ROOT / "configs" / "missions" / f"{mission}.toml", seed=seed,
                      overrides=None if on else OFF)
    res = Simulation(lm).run()
    m = lm.mission
    eps, delta = true_errors(res.truth, m.formation.d)
    after = res.truth["t"] >= m.settle_time
    e, dl = eps[after], delta[after]
    out = {"eps_rms": float(np.sqrt(np.mean(e ** 2))),
           "delta_p95": float(np.percentile(np.abs(dl), 95)),
           "eps_max": float(np.abs(e).max()), "delta_max": float(np.abs(dl).max())}
    out.update(depth_error(res.truth, res.estimates))
    return out


def row(mission: str, on: bool, runs: list[dict[str, float]]) -> str:
    bound = BOUND.get(mission, 1.5)
    within = sum(max(r["eps_max"], r["delta_max"]) <= bound for r in runs)
    mean = {k: float(np.mean([r[k] for r in runs])) for k in ("eps_rms", "delta_p95")}
    worst = max(max(r["eps_max"], r["delta_max"]) for r in runs)
    dz = [r["depth_err_p95"] for r in runs if np.isfinite(r["depth_err_p95"])]
    dz_s = f"{max(dz):.2f}" if dz else "-"
    return (f"| {mission} | {'on' if on else 'off (surface assumption)'} | {len(runs)} | "
            f"{mean['eps_rms']:.2f} | {mean['delta_p95']:.2f} | {worst:.2f} | "
            f"{within}/{len(runs)} (<= {bound:g} m) | {dz_s} | "
            f"{max(r['depth_max'] for r in runs):.1f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="seeds 1..N of each case")
    ap.add_argument("--workers", type=int, default=2, help="processes")
    ap.add_argument("--missions", nargs="*", default=list(MISSIONS), choices=MISSIONS)
    args = ap.parse_args()
    print(f"python {platform.python_version()}, {platform.machine()}, {os.cpu_count()} cpus; "
          f"seeds 1..{args.seeds}, {args.workers} workers")
    print()
    print("| mission | slant projection | seeds | eps_rms mean [m] | delta_p95 mean [m] | "
          "worst max abs(eps), abs(delta) [m] | seeds within | depth err p95, worst seed [m] "
          "| deepest [m] |")
    print("|---|---|---|---|---|---|---|---|---|")
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        for mission in args.missions:
            for on in (True, False):
                jobs = [(mission, on, s) for s in range(1, args.seeds + 1)]
                print(row(mission, on, list(pool.map(one, jobs))), flush=True)
    print(f"\nwall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
