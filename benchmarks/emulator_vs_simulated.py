"""The paper mission through the emulated EvoLogics modems against the simulated modem.

    python benchmarks/emulator_vs_simulated.py --seeds 10 --out DIR [--first S]
        [--variant paper|improved] [--port-base B]

For each seed S..S+N-1, ``medusa-sitl run`` of ``configs/missions/paper_lawnmower.toml``
(simulated modem) and of ``paper_lawnmower_evologics.toml`` (the same mission, every
modem an emulated S2C driven over TCP by the daemons' EvoLogics drivers, ranges on the
modems' clocks); ``--variant improved``: ``paper_lawnmower_improved.toml`` and
``paper_lawnmower_improved_evologics.toml``. One after the other (lockstep: the numbers
do not depend on the machine's load). Run folders ``DIR/seed<s>_<mission>`` are kept;
one that already holds its ``metrics.json`` is read, not run again. Prints a table per
seed and the mean and largest differences (metres, from ground truth after the settle
time), and how many of the replies both runs ranged carry another piggybacked heading
(a reply's payload is built when its modem is handed it: one lockstep frame before its
start on the simulated modem, ``ims_lead`` = 0.2 s on the S2C, so the leader's compass is
read in another frame) or got another decision (accepted, outlier) from the follower.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = {"paper": ("paper_lawnmower", "paper_lawnmower_evologics"),
            "improved": ("paper_lawnmower_improved", "paper_lawnmower_improved_evologics")}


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


def replies_compared(sim: Path, evo: Path) -> tuple[int, int, int]:
    """Replies ranged in both runs (matched by reply time and leader), those whose heading
    differs, and those the follower judged differently (accepted, outlier)."""
    def rows(folder: Path) -> dict[tuple[str, str], dict[str, str]]:
        with (folder / "ranges.csv").open() as f:
            return {(r["t"], r["leader"]): r for r in csv.DictReader(f)}
    a, b = rows(sim), rows(evo)
    both = a.keys() & b.keys()
    heading = sum(a[k]["heading"] != b[k]["heading"] for k in both)
    decided = sum((a[k]["accepted"], a[k]["outlier"]) != (b[k]["accepted"], b[k]["outlier"])
                  for k in both)
    return len(both), heading, decided


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--first", type=int, default=1, help="first seed")
    p.add_argument("--variant", choices=sorted(MISSIONS), default="paper")
    p.add_argument("--out", required=True)
    p.add_argument("--port-base", type=int, default=17200)
    a = p.parse_args()
    out = Path(a.out)
    print("| seed | eps_rms sim / evo | delta_p95 sim / evo | delta_max sim / evo "
          "| ranges sim / evo | pass sim / evo | replies in both: heading differs / "
          "decision differs |")
    print("|------|-------------------|---------------------|---------------------"
          "|------------------|----------------|------------------------------------|")
    d_eps, d_delta, rows = [], [], []
    for s in range(a.first, a.first + a.seeds):
        names = MISSIONS[a.variant]
        sim, evo = (metrics(m, s, out, a.port_base) for m in names)
        both, heading, decided = replies_compared(*(out / f"seed{s}_{m}" for m in names))
        rows.append((sim, evo))
        d_eps.append(evo["eps_rms"] - sim["eps_rms"])
        d_delta.append(evo["delta_p95"] - sim["delta_p95"])
        print(f"| {s:4d} | {sim['eps_rms']:6.3f} / {evo['eps_rms']:6.3f} | "
              f"{sim['delta_p95']:7.3f} / {evo['delta_p95']:7.3f} | "
              f"{sim['delta_max']:7.3f} / {evo['delta_max']:7.3f} | "
              f"{sim['ranges_ok']:3d}/{sim['ranges_requested']:3d} / "
              f"{evo['ranges_ok']:3d}/{evo['ranges_requested']:3d} | "
              f"{'yes' if sim['passed'] else 'no':>3} / {'yes' if evo['passed'] else 'no':>3} | "
              f"{both}: {heading} / {decided} |",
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
