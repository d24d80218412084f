"""Formation accuracy over many seeds: the paper's variant and ours side by side.

    python benchmarks/formation_accuracy.py [--workers 2] [--paper-seeds 20]
        [--harsh-seeds 20] [--random-seeds 50]

Every run is a full in-process simulation (``medusa-sitl simulate``) scored on ground
truth after the mission's settle time. Prints one table; see benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from multiprocessing import Pool
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl.simulate import simulate_mission  # noqa: E402

MISSIONS = ROOT / "configs" / "missions"
RANDOM_START = {"follower": {"start": {"random_offset_max": 10.0, "random_heading_max_deg": 60.0}}}
FRAME_LOSS_40 = {"channel": {"loss_prob": 0.4}}
KEYS = ("eps_rms", "eps_max", "delta_p95", "delta_max", "converged", "following", "ranges_ok",
        "ranges_requested", "real_time_factor")


def one(job: tuple[str, int, dict]) -> dict:
    mission, seed, overrides = job
    m = simulate_mission(str(MISSIONS / mission), seed, overrides).metrics
    return {k: m[k] for k in KEYS}


def cases(a: argparse.Namespace) -> list[tuple[str, str, dict, int]]:
    return [
        ("paper mission, paper variant", "paper_lawnmower.toml", {}, a.paper_seeds),
        ("paper mission, improved", "paper_lawnmower_improved.toml", {}, a.paper_seeds),
        ("harsh (40 % range loss), paper variant", "harsh.toml", {}, a.harsh_seeds),
        ("harsh (40 % range loss), improved", "harsh_improved.toml", {}, a.harsh_seeds),
        ("harsh, 40 % frame loss, improved", "harsh_improved.toml", FRAME_LOSS_40, a.harsh_seeds),
        ("random start <=10 m, +-60 deg, paper variant", "paper_lawnmower.toml", RANDOM_START,
         a.random_seeds),
        ("random start <=10 m, +-60 deg, improved", "paper_lawnmower_improved.toml",
         RANDOM_START, a.random_seeds),
    ]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--paper-seeds", type=int, default=20)
    p.add_argument("--harsh-seeds", type=int, default=20)
    p.add_argument("--random-seeds", type=int, default=50)
    a = p.parse_args()
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, {a.workers} worker processes")
    hdr = (f"| {'case':46} | seeds | eps_rms mean/max | eps_max max | delta_p95 mean/max | "
           f"delta_max max | delta_max < 4 m | eps, delta <= 3 m | ranges ok | converged | "
           f"following |")
    print(hdr)
    print("|" + "|".join("-" * (len(c)) for c in hdr.split("|")[1:-1]) + "|")
    t0 = time.perf_counter()
    with Pool(a.workers) as pool:
        for name, mission, ov, n in cases(a):
            if n <= 0:
                continue
            res = pool.map(one, [(mission, s, ov) for s in range(1, n + 1)])

            def col(k, res=res):
                return [r[k] for r in res]

            ok = sum(col("ranges_ok")) / max(1, sum(col("ranges_requested")))
            eps_rms = col("eps_rms")
            print(
                f"| {name:46} | {n:5d} | {sum(eps_rms) / n:6.2f} / {max(eps_rms):6.2f}"
                f" | {max(col('eps_max')):11.2f} | {sum(col('delta_p95')) / n:7.2f} / "
                f"{max(col('delta_p95')):8.2f} | {max(col('delta_max')):13.2f} | "
                f"{sum(d < 4.0 for d in col('delta_max')):8d}/{n:<6d} | "
                f"{sum(max(r['eps_max'], r['delta_max']) <= 3.0 for r in res):10d}/{n:<6d} | "
                f"{ok:9.0%} | "
                f"{sum(col('converged')):4d}/{n:<4d} | {sum(col('following')):4d}/{n:<4d} |",
                flush=True,
            )
    print(f"# {time.perf_counter() - t0:.0f} s wall in all; metres, after the 60 s settle time, "
          "from ground truth")


if __name__ == "__main__":
    main()
