"""Multi-process SITL speed: lockstep ``medusa-sitl run`` against ``simulate``, same run.

    python benchmarks/sitl_speed.py [--mission configs/missions/paper_lawnmower_improved.toml]
        [--baseline ../wt-base] [--cpus 0] [--no-simulate] [--compile]

Runs the in-process simulator and the multi-process SITL (world + three daemons, lockstep,
as fast as the processes answer) on the same mission and seed, one after the other, and
prints each one's real-time factor and their ratio (wall time of the whole run, start-up
of the processes included). ``--baseline DIR``: the same commands from another checkout
(a worktree of main; its modules first on the path), interleaved with this one's, and the
ratio of the two; ``--cpus 0``: every process pinned to those cores (a shared machine).
``--compile``: byte-compile the project's modules of every checkout first (``compileall``
into their ``__pycache__``), as an installed copy has them: where ``PYTHONDONTWRITEBYTECODE``
is set no process writes them, and each of the five processes of a run then compiles
every module it imports from source (about a second of CPU each, the generated MAVLink
dialect most of it).
"""

from __future__ import annotations

import argparse
import compileall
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


def timed(argv: list[str], root: Path = ROOT) -> tuple[float, dict]:
    """Wall time [s] and metrics of one command run from checkout ``root``."""
    env = dict(os.environ, PYTHONPATH=str(root))
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        p = subprocess.run([*argv, "--out", d, "--no-figures", "--quiet"], capture_output=True,
                           text=True, cwd=root, env=env)
        wall = time.perf_counter() - t0
        if p.returncode not in (0, 1):
            sys.exit(f"{argv} failed ({p.returncode}):\n{p.stdout}{p.stderr}")
        return wall, json.loads((Path(d) / "metrics.json").read_text())


def median(rows: list[tuple[float, dict]]) -> tuple[float, dict]:
    return sorted(rows, key=lambda r: r[0])[len(rows) // 2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mission",
                    default=str(ROOT / "configs" / "missions" / "paper_lawnmower_improved.toml"))
    ap.add_argument("--port-base", type=int, default=None,
                    help="base port of the SITL runs (default: a free block)")
    ap.add_argument("--gcs-port", type=int, default=None,
                    help="the daemons' GCS telemetry port (default: a free one)")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved runs of each; median")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="another checkout run side by side (e.g. a worktree of main)")
    ap.add_argument("--cpus", default=None, help="pin every process to these cores: 0 or 0,1")
    ap.add_argument("--no-simulate", action="store_true", help="only `medusa-sitl run`")
    ap.add_argument("--compile", action="store_true",
                    help="byte-compile each checkout's modules first (as installed)")
    a = ap.parse_args()
    if a.cpus is not None:
        os.sched_setaffinity(0, {int(c) for c in a.cpus.split(",")})  # children inherit it
    cli = [sys.executable, "-m", "sitl.cli"]
    trees = {"this": ROOT} if a.baseline is None else {"baseline": a.baseline.resolve(),
                                                       "this": ROOT}
    if a.compile:
        for root in trees.values():
            for pkg in ("medusa_onboard", "sitl"):
                compileall.compile_dir(root / pkg, quiet=1)
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; mission {Path(a.mission).name}; pinned to cpus "
          f"{sorted(os.sched_getaffinity(0))}; byte-compiled first: "
          f"{'yes' if a.compile else 'no'}; load average {os.getloadavg()[0]:.1f}")
    sims: dict[str, list] = {k: [] for k in trees}
    runs: dict[str, list] = {k: [] for k in trees}
    for _ in range(a.repeat):
        for name, root in trees.items():
            if not a.no_simulate:
                sims[name].append(timed([*cli, "simulate", a.mission], root))
            runs[name].append(timed([*cli, "run", a.mission,
                                     "--port-base", str(a.port_base or free_port_base()),
                                     "--gcs-port", str(a.gcs_port or free_udp_port())], root))
    print(f"| checkout | shell | sim s | wall s (whole command, median of {a.repeat}) | "
          "runs [s] | real-time factor | delta_max [m] |")
    print("|---|---|---|---|---|---|---|")
    for name in trees:
        for shell, rows in (("simulate (1 process)", sims[name]),
                            ("run (world + 3 daemons, lockstep)", runs[name])):
            if not rows:
                continue
            w, m = median(rows)
            each = ", ".join(f"{r[0]:.1f}" for r in rows)
            print(f"| {name} | {shell} | {m['sim_seconds']:.0f} | {w:.1f} | {each} | "
                  f"{m['sim_seconds'] / w:.0f}x | {m['delta_max']:.2f} |")
    w_run = median(runs["this"])[0]
    if sims["this"]:
        print(f"# run / simulate wall-time ratio: {w_run / median(sims['this'])[0]:.1f}")
    if a.baseline is not None:
        print(f"# run: baseline / this wall-time ratio {median(runs['baseline'])[0] / w_run:.2f}"
              " (the speed-up); target for run: >= 100x")


if __name__ == "__main__":
    main()
