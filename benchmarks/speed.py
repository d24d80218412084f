"""Simulation speed: real-time factor of the paper mission in one process on one core.

    python benchmarks/speed.py [--repeat 3]

Pins itself to one core where the OS allows it (``os.sched_setaffinity``), runs the paper
mission (and the improved variant) ``--repeat`` times each, interleaved, and prints the
best and median real-time factor (simulated seconds per wall second, figures not counted).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl.simulate import simulate_mission  # noqa: E402

MISSIONS = ["paper_lawnmower.toml", "paper_lawnmower_improved.toml", "harsh.toml"]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeat", type=int, default=3)
    a = p.parse_args()
    pinned = "no"
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
        pinned = "yes"
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, pinned to one core: {pinned}")
    rtf: dict[str, list[float]] = {m: [] for m in MISSIONS}
    sim_s: dict[str, float] = {}
    for _ in range(a.repeat):
        for m in MISSIONS:
            met = simulate_mission(str(ROOT / "configs" / "missions" / m)).metrics
            rtf[m].append(met["real_time_factor"])
            sim_s[m] = met["sim_seconds"]
    print("| mission | sim s | wall s (median) | real-time factor best | median | target |")
    print("|---|---|---|---|---|---|")
    for m in MISSIONS:
        med = statistics.median(rtf[m])
        print(f"| {m} | {sim_s[m]:.0f} | {sim_s[m] / med:.2f} | {max(rtf[m]):.0f}x | "
              f"{med:.0f}x | >= 200x |")


if __name__ == "__main__":
    main()
