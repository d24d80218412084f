"""The paper mission through the emulated EvoLogics modems against the simulated modem.

    python benchmarks/emulator_vs_simulated.py --seeds 10 --out DIR [--port-base B]

For each seed 1..N, ``medusa-sitl run`` of ``configs/missions/paper_lawnmower.toml``
(simulated modem) and of ``paper_lawnmower_evologics.toml`` (the same mission, every
modem an emulated S2C driven over TCP by the daemons' EvoLogics drivers, ranges on the
modems' clocks), one after the other (lockstep: the numbers do not depend on the
machine's load). Run folders ``DIR/seed<s>_<mission>`` are kept; one that already holds
its ``metrics.json`` is read, not run again. Prints a table per seed and the mean and
largest differences (metres, from ground truth after the settle time).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ("paper_lawnmower", "paper_lawnmower_evologics")


def metrics(mission: str, seed: int, out: Path, port_base: int) -> dict:
    folder = out / f"seed{seed}_{mission}"
    done = folder / "metrics.json"
    if done.exists() and json.loads(done.read_text()).get("seed") == seed:
        return json.loads(done.read_text())
    subprocess.run([sys.executable, "-m", "sitl.cli", "run",
                    str(ROOT / "configs/missions" / f"{mission}.toml"), "--seed", str(seed),
                    "--out", str(folder), "--port-base", str(port_base), "--no-figures",
                    "--quiet"], cwd=ROOT, check=False, capture_output=True)
    return json.loads(done.read_text())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--out", required=True)
    p.add_argument("--port-base", type=int, default=17200)
    a = p.parse_args()
    out = Path(a.out)
    print("| seed | eps_rms sim / evo | delta_p95 sim / evo | delta_max sim / evo "
          "| ranges sim / evo | pass sim / evo |")
    print("|------|-------------------|---------------------|---------------------"
          "|------------------|----------------|")
    d_eps, d_delta, rows = [], [], []
    for s in range(1, a.seeds + 1):
        sim, evo = (metrics(m, s, out, a.port_base) for m in MISSIONS)
        rows.append((sim, evo))
        d_eps.append(evo["eps_rms"] - sim["eps_rms"])
        d_delta.append(evo["delta_p95"] - sim["delta_p95"])
        print(f"| {s:4d} | {sim['eps_rms']:6.3f} / {evo['eps_rms']:6.3f} | "
              f"{sim['delta_p95']:7.3f} / {evo['delta_p95']:7.3f} | "
              f"{sim['delta_max']:7.3f} / {evo['delta_max']:7.3f} | "
              f"{sim['ranges_ok']:3d}/{sim['ranges_requested']:3d} / "
              f"{evo['ranges_ok']:3d}/{evo['ranges_requested']:3d} | "
              f"{'yes' if sim['passed'] else 'no':>3} / {'yes' if evo['passed'] else 'no':>3} |",
              flush=True)
    for name, k in (("eps_rms", "eps_rms"), ("delta_p95", "delta_p95")):
        sims = [r[0][k] for r in rows]
        evos = [r[1][k] for r in rows]
        print(f"# {name}: mean sim {statistics.fmean(sims):.3f}, evo "
              f"{statistics.fmean(evos):.3f} m")
    for name, d in (("eps_rms", d_eps), ("delta_p95", d_delta)):
        print(f"# {name} evo - sim: mean {statistics.fmean(d):+.3f} m, median "
              f"{statistics.median(d):+.3f} m, largest |d| {max(abs(x) for x in d):.3f} m")


if __name__ == "__main__":
    main()
