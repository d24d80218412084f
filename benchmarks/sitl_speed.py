"""Multi-process SITL speed: lockstep ``medusa-sitl run`` against ``simulate``, same run.

    python benchmarks/sitl_speed.py [--mission configs/missions/paper_lawnmower_improved.toml]

Runs the in-process simulator and the multi-process SITL (world + three daemons, lockstep,
as fast as the processes answer) on the same mission and seed, one after the other, and
prints each one's real-time factor and their ratio (wall time of the whole run, start-up
of the processes included).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from conftest import free_port_base, free_udp_port  # noqa: E402  (free ports, as the tests)


def timed(argv: list[str]) -> tuple[float, dict]:
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        p = subprocess.run([*argv, "--out", d, "--no-figures", "--quiet"], capture_output=True,
                           text=True, cwd=ROOT)
        wall = time.perf_counter() - t0
        if p.returncode not in (0, 1):
            sys.exit(f"{argv} failed ({p.returncode}):\n{p.stdout}{p.stderr}")
        return wall, json.loads((Path(d) / "metrics.json").read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mission",
                    default=str(ROOT / "configs" / "missions" / "paper_lawnmower_improved.toml"))
    ap.add_argument("--port-base", type=int, default=None,
                    help="base port of the SITL runs (default: a free block)")
    ap.add_argument("--gcs-port", type=int, default=None,
                    help="the daemons' GCS telemetry port (default: a free one)")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved runs of each; median")
    a = ap.parse_args()
    cli = [sys.executable, "-m", "sitl.cli"]
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; mission {Path(a.mission).name}")
    sims, runs = [], []
    for _ in range(a.repeat):
        sims.append(timed([*cli, "simulate", a.mission]))
        runs.append(timed([*cli, "run", a.mission,
                           "--port-base", str(a.port_base or free_port_base()),
                           "--gcs-port", str(a.gcs_port or free_udp_port())]))
    (w_sim, m_sim), (w_run, m_run) = (sorted(x, key=lambda r: r[0])[len(x) // 2]
                                      for x in (sims, runs))
    print(f"| shell | sim s | wall s (whole command, median of {a.repeat}) | real-time factor |"
          " delta_max [m] |")
    print("|---|---|---|---|---|")
    for name, w, m in (("simulate (1 process)", w_sim, m_sim),
                       ("run (world + 3 daemons, lockstep)", w_run, m_run)):
        print(f"| {name} | {m['sim_seconds']:.0f} | {w:.1f} | {m['sim_seconds'] / w:.0f}x | "
              f"{m['delta_max']:.2f} |")
    print(f"# run / simulate wall-time ratio: {w_run / w_sim:.1f}; target for run: >= 50x")


if __name__ == "__main__":
    main()
