"""A fleet's ``medusa-sitl run`` (one daemon per vehicle, lockstep) against ``simulate`` of
the same mission and seed: how far the two shells' numbers are apart.

    python benchmarks/fleet_run_vs_simulate.py [--mission configs/missions/fleet_tdma_k2.toml]
        [--seeds 2] [--port-base 23400]

Per seed: ``simulate`` in process, ``run`` as the real command (world and daemons as
subprocesses, lockstep, no figures). Printed, one markdown table: per follower the run's
eps_rms, delta_p95, delta_max [m] minus simulate's, its ranges_ok difference, the largest
horizontal distance [m] between its true positions in the two shells at the same
simulated time (the truth tables' common frames) and, per run, the closest approach
difference [m] and sim_seconds difference [s]. See benchmarks/README.md, "A fleet in the
multi-process SITL".
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl.mission import load_mission  # noqa: E402
from sitl.multiprocess.tables import read_table  # noqa: E402
from sitl.multiprocess.vehicles import truth_columns  # noqa: E402
from sitl.results.fleet import track_gap  # noqa: E402
from sitl.simulate import Simulation  # noqa: E402

KEYS = ("eps_rms", "delta_p95", "delta_max")


def run_shell(mission: Path, seed: int, out: Path, base: int) -> dict:
    argv = [sys.executable, "-m", "sitl.cli", "run", str(mission), "--out", str(out),
            "--seed", str(seed), "--port-base", str(base), "--gcs-port", str(base - 1),
            "--vehicles", str(ROOT / "configs" / "vehicles"), "--no-figures", "--quiet"]
    p = subprocess.run(argv, capture_output=True, text=True, timeout=1800, cwd=ROOT)
    if p.returncode not in (0, 1):
        raise SystemExit(f"run seed {seed} exited {p.returncode}: {p.stderr}")
    return json.loads((out / "metrics.json").read_text())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mission", default=str(ROOT / "configs/missions/fleet_tdma_k2.toml"))
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--port-base", type=int, default=23400)
    a = ap.parse_args()
    mission = Path(a.mission)
    print("| seed | follower | d eps_rms | d delta_p95 | d delta_max | d ranges_ok | "
          "max position gap [m] | d closest approach [m] | d sim_seconds [s] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for seed in range(1, a.seeds + 1):
        lm = load_mission(mission, seed=seed)
        sim_res = Simulation(lm).run()
        sim = sim_res.metrics
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp)
            run = run_shell(mission, seed, out, a.port_base)
            truth = read_table(out / "truth.csv", truth_columns(lm))
        d_close = run["closest_approach_min"] - sim["closest_approach_min"]
        d_t = run["sim_seconds"] - sim["sim_seconds"]
        for i in lm.plan.follower_ids:
            fr, fs = run["followers"][str(i)], sim["followers"][str(i)]
            diffs = " | ".join(f"{fr[k] - fs[k]:+.4f}" for k in KEYS)
            print(f"| {seed} | {i} ({fs['slot']}) | {diffs} | "
                  f"{fr['ranges_ok'] - fs['ranges_ok']:+d} | "
                  f"{track_gap(truth, sim_res.truth, i):.3f} | {d_close:+.3f} | "
                  f"{d_t:+.1f} |", flush=True)


if __name__ == "__main__":
    main()
