"""Simulation speed: real-time factor of the paper missions in one process on one core.

    python benchmarks/speed.py [--repeat 3] [--baseline PATH]

Pins itself to one core where the OS allows it (``os.sched_setaffinity``; the runs inherit
it) and runs each mission ``--repeat`` times, every run in a fresh subprocess of this
interpreter, interleaved. With ``--baseline PATH`` (another checkout, e.g. a worktree of
main) every run of this tree is paired with the same run of PATH's code, alternately first,
so a loaded host slows both alike; the table then shows both and their ratio. The figure is
the real-time factor (simulated seconds per wall second of the simulation loop: loading,
CSV and figures not counted).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ["paper_lawnmower.toml", "paper_lawnmower_improved.toml", "harsh.toml"]

# One run in a subprocess: the tree's own code first on sys.path (ahead of any installed
# copy), the mission from this tree's configs so both trees run the very same file.
_ONE_RUN = """
import json, sys, time
sys.path.insert(0, sys.argv[1])
from sitl.mission import load_mission
from sitl.simulate import Simulation
sim = Simulation(load_mission(sys.argv[2]))
c0 = time.process_time()
m = sim.run().metrics
cpu = time.process_time() - c0
print(json.dumps({"rtf": m["real_time_factor"], "cpu": m["sim_seconds"] / cpu,
                  "sim_s": m["sim_seconds"]}))
"""


def run_once(tree: Path, mission: Path) -> dict[str, float]:
    """One run of ``mission`` by ``tree``'s code: real-time factor ``rtf`` (wall clock, the
    run's metric), ``cpu`` (simulated seconds per CPU second of the process: less
    sensitive to a busy host) and simulated seconds ``sim_s``."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run([sys.executable, "-c", _ONE_RUN, str(tree), str(mission)],
                         check=True, capture_output=True, text=True, env=env, cwd=tree)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--baseline", type=Path, default=None,
                   help="another checkout whose code runs the same missions, interleaved")
    p.add_argument("--missions", nargs="+", default=MISSIONS, metavar="FILE",
                   help="mission files in configs/missions/ (default: the three below)")
    a = p.parse_args()
    if a.baseline is not None and not (a.baseline / "sitl" / "simulate.py").is_file():
        p.error(f"--baseline {a.baseline}: no sitl/simulate.py there")
    pinned = "no"
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
        pinned = "yes"
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, pinned to one core: {pinned}, "
          f"load average {os.getloadavg()[0]:.1f}" if hasattr(os, "getloadavg") else "")
    trees = {"branch": ROOT} if a.baseline is None else {"main": a.baseline, "branch": ROOT}
    runs: dict[tuple[str, str], list[dict[str, float]]] = {
        (t, m): [] for t in trees for m in a.missions}
    for k in range(a.repeat):
        for m in a.missions:
            for t in list(trees) if k % 2 == 0 else list(reversed(trees)):
                runs[t, m].append(run_once(trees[t], ROOT / "configs" / "missions" / m))

    def med(t: str, m: str, key: str) -> float:
        return statistics.median(r[key] for r in runs[t, m])

    def best(t: str, m: str) -> float:
        return max(r["rtf"] for r in runs[t, m])

    if a.baseline is None:
        print("| mission | sim s | wall s (median) | real-time factor best | median "
              "| per CPU s (median) |")
        print("|---|---|---|---|---|---|")
        for m in a.missions:
            sim_s = runs["branch", m][0]["sim_s"]
            print(f"| {m} | {sim_s:.0f} | {sim_s / med('branch', m, 'rtf'):.2f} | "
                  f"{best('branch', m):.0f}x | {med('branch', m, 'rtf'):.0f}x | "
                  f"{med('branch', m, 'cpu'):.0f}x |")
        return
    print(f"# main: {a.baseline}, branch: {ROOT}, {a.repeat} runs each, interleaved; "
          "real-time factor on the wall clock (per CPU second in brackets); paired: the "
          "median of the ratios of the runs made one after the other")
    print("| mission | sim s | main median | branch median | ratio | paired ratio | main best "
          "| branch best | ratio |")
    print("|---|---|---|---|---|---|---|---|---|")
    for m in a.missions:
        sim_s = runs["branch", m][0]["sim_s"]
        mw, bw = med("main", m, "rtf"), med("branch", m, "rtf")
        mc, bc = med("main", m, "cpu"), med("branch", m, "cpu")
        pairs = list(zip(runs["main", m], runs["branch", m], strict=True))
        pw = statistics.median(b["rtf"] / r["rtf"] for r, b in pairs)
        pc = statistics.median(b["cpu"] / r["cpu"] for r, b in pairs)
        print(f"| {m} | {sim_s:.0f} | {mw:.0f}x ({mc:.0f}x) | {bw:.0f}x ({bc:.0f}x) "
              f"| {bw / mw:.2f} ({bc / mc:.2f}) | {pw:.2f} ({pc:.2f}) | {best('main', m):.0f}x "
              f"| {best('branch', m):.0f}x | {best('branch', m) / best('main', m):.2f} |")


if __name__ == "__main__":
    main()
