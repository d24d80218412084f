"""A fleet in the in-process simulator (issue 19): every follower's errors on its slot and
the closest approach of any two vehicles, per mission and seed.

    python benchmarks/fleet_sim.py [--seeds 3] [--workers 1] [--case NAME ...]

Each run is a full ``medusa-sitl simulate`` of the case's mission (with its overrides),
scored on ground truth after the settle time: per follower eps_rms, eps_max, delta_p95,
delta_max [m] against its own slot and whether it passed the mission's criteria; per run
the closest approach [m] over the whole run and after the settle time, with its pair.
Prints one markdown table; see benchmarks/README.md, "A fleet in the simulator".
"""

from __future__ import annotations

import argparse
import sys
from multiprocessing import Pool
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl.mission import load_mission  # noqa: E402
from sitl.results.metrics import record_verdict  # noqa: E402
from sitl.simulate import Simulation  # noqa: E402

MISSIONS = ROOT / "configs" / "missions"
CASES = {
    "k1 tdma": ("fleet_k1.toml", {}),
    "k2 tdma (fleet_tdma_k2)": ("fleet_tdma_k2.toml", {}),
    "k4 tdma": ("fleet_k4.toml", {}),
    "k6 broadcast (fleet_k6; tdma at K = 6 is refused)": ("fleet_k6.toml", {}),
    "paper variant, k1, tdma cycle of k2 (slot 4 s)": ("paper_lawnmower.toml",
                                                       {"ranging": {"slot": 4.0}}),
}


def run(job: tuple[str, int]) -> tuple[str, int, dict]:
    name, seed = job
    file, over = CASES[name]
    lm = load_mission(MISSIONS / file, seed=seed, overrides=over)
    m = Simulation(lm).run().metrics
    record_verdict(m, lm.mission)
    return name, seed, m


def _pair(table: dict) -> str:
    key = min(table, key=table.get)
    return f"{table[key]:.2f} ({key})"


def rows(name: str, seed: int, m: dict) -> list[str]:
    fleet = m.get("followers") or {"1": m}
    out = []
    for i, fm in fleet.items():
        near = f"{_pair(m['closest_approach'])} / {_pair(m['closest_approach_settled'])}" \
            if "closest_approach" in m else "-"
        out.append(f"| {name} | {seed} | {i} ({fm.get('slot', 'paper')}) | "
                   f"{fm['eps_rms']:.3f} | {fm['eps_max']:.3f} | {fm['delta_p95']:.3f} | "
                   f"{fm['delta_max']:.3f} | {'pass' if fm['passed'] else 'FAIL'} | {near} |")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--case", action="append", choices=sorted(CASES), default=None)
    a = ap.parse_args()
    jobs = [(c, s) for c in (a.case or CASES) for s in range(1, a.seeds + 1)]
    with Pool(a.workers) as pool:
        results = pool.map(run, jobs, chunksize=1)
    print("| case | seed | follower (slot) | eps_rms | eps_max | delta_p95 | delta_max | "
          "criteria | closest approach [m] (pair): run / after settle |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, seed, m in results:
        print("\n".join(rows(name, seed, m)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
