"""The three ranging schemes on the improved paper mission, and owtt against clock drift.

    taskset -c 0 python benchmarks/ranging_schemes.py [--seeds 3]

Each row is a full in-process simulation (``medusa-sitl simulate``), scored on ground
truth after the mission's settle time: tdma = paper_lawnmower_improved.toml, broadcast =
paper_lawnmower_broadcast.toml, owtt = paper_lawnmower_owtt.toml (its follower clock 1 ppm
fast, the estimator's drift prior 1 ppm), then owtt with the follower's clock at 0.1 / 1 /
10 ppm (an override of ``fleet.followers``) with the estimator's drift prior at 1 ppm and
at 10 ppm (``follower.core.owtt.drift_ppm``). The update period per leader is measured on
the follower's range log: the mean time between two ranges of the same leader (one-way
and two-way alike), the worst of the two leaders. Prints one table (benchmarks/README.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl.simulate import simulate_mission  # noqa: E402

MISSIONS = ROOT / "configs" / "missions"
SCHEMES = (("tdma", "paper_lawnmower_improved.toml"),
           ("broadcast", "paper_lawnmower_broadcast.toml"),
           ("owtt", "paper_lawnmower_owtt.toml"))


def row(label: str, mission: str, seed: int, overrides: dict | None = None) -> str:
    r = simulate_mission(str(MISSIONS / mission), seed=seed, overrides=overrides)
    m = r.metrics
    return (f"| {label} | {seed} | {m['eps_rms']:.3f} | {m['delta_p95']:.3f} | "
            f"{m['eps_max']:.3f} | {m['delta_max']:.3f} | {m['update_period_worst']:.2f} | "
            f"{m['following_fraction']:.3f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="seeds 1..N (default 3)")
    args = ap.parse_args()
    print("| scheme | seed | eps_rms [m] | delta_p95 [m] | eps_max [m] | delta_max [m] | "
          "period per leader [s] | in formation |")
    print("|---|---|---|---|---|---|---|---|")
    seeds = range(1, args.seeds + 1)
    for label, mission in SCHEMES:
        for seed in seeds:
            print(row(label, mission, seed), flush=True)
    for prior in (1.0, 10.0):
        for ppm in (0.1, 1.0, 10.0):
            ov = {"fleet": {"followers": [{"id": 1, "clock_drift_ppm": ppm}]},
                  "follower": {"core": {"owtt": {"drift_ppm": prior}}}}
            for seed in seeds:
                print(row(f"owtt {ppm:g} ppm, prior {prior:g} ppm", "paper_lawnmower_owtt.toml",
                          seed, ov), flush=True)


if __name__ == "__main__":
    main()
