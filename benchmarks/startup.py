"""Start-up cost of the command-line programs, this tree beside an older checkout.

    python benchmarks/startup.py [--against DIR] [--repeat 5]

Times, as whole processes (interpreter start included), ``medusa-sitl --help``,
``medusa-onboard --help``, a mission with a config error, a vehicle config error and the
paper mission's whole ``simulate`` command (with and without figures), each ``--repeat``
times, interleaved between the trees so both see the same machine load, and prints the
median wall time of each and their ratio. ``--against DIR`` is a checkout of another
revision (e.g. ``git worktree add /tmp/old REV``); the tree under test is put first on
``PYTHONPATH``, so both run with the same installed dependencies. Then prints the top
cumulative entries of ``python -X importtime -c 'import sitl.cli'`` for each tree.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MISSION = "configs/missions/paper_lawnmower.toml"


def _bad_mission(tmp: Path) -> Path:
    p = tmp / "bad.toml"
    p.write_text(f'extends = "{ROOT / MISSION}"\n[formation]\nd = -1.0\n')
    return p


def _bad_vehicle(tmp: Path) -> Path:
    p = tmp / "bad_vehicle.toml"
    src = (ROOT / "configs" / "vehicles" / "leader2.toml").read_text()
    p.write_text(src.replace("sysid = 2", "sysid = 999", 1))
    return p


def cases(tmp: Path) -> dict[str, list[str]]:
    py = sys.executable
    out = str(tmp / "run")
    return {
        "medusa-sitl --help": [py, "-m", "sitl.cli", "--help"],
        "medusa-onboard --help": [py, "-m", "medusa_onboard.daemon", "--help"],
        "simulate, mission config error": [py, "-m", "sitl.cli", "simulate",
                                           str(_bad_mission(tmp)), "--out", out + "_bad"],
        "medusa-onboard, vehicle config error": [py, "-m", "medusa_onboard.daemon", "--config",
                                                 str(_bad_vehicle(tmp))],
        "simulate paper mission, no figures": [py, "-m", "sitl.cli", "simulate", MISSION,
                                               "--quiet", "--no-figures", "--out", out + "_nf"],
        "simulate paper mission, figures": [py, "-m", "sitl.cli", "simulate", MISSION,
                                            "--quiet", "--out", out + "_f"],
    }


def run_once(argv: list[str], tree: Path) -> float:
    """Wall time [s] of one run of ``argv`` in ``tree``; its ``--out`` folder starts absent."""
    if "--out" in argv:
        shutil.rmtree(argv[argv.index("--out") + 1], ignore_errors=True)
    env = dict(os.environ, PYTHONPATH=str(tree))
    t0 = time.perf_counter()
    subprocess.run(argv, cwd=tree, env=env, capture_output=True, timeout=300, check=False)
    return time.perf_counter() - t0


def importtime(tree: Path, top: int = 8) -> list[tuple[int, str]]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    p = subprocess.run([sys.executable, "-X", "importtime", "-c", "import sitl.cli"], cwd=tree,
                       env=env, capture_output=True, text=True, timeout=120, check=True)
    rows = []
    for line in p.stderr.splitlines():
        m = re.match(r"import time:\s+\d+ \|\s+(\d+) \|(\s*)(\S+)", line)
        if m and len(m.group(2)) <= 3:  # top-level and first-level imports
            rows.append((int(m.group(1)), m.group(3)))
    return sorted(rows, reverse=True)[:top]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--against", type=Path, help="checkout of an older revision")
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    trees = {"this tree": ROOT}
    if a.against is not None:
        trees = {"older": a.against.resolve(), **trees}
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; median of {a.repeat} interleaved runs [s]")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        cs = cases(tmp)
        times: dict[tuple[str, str], list[float]] = {}
        for _ in range(a.repeat):
            for name, argv in cs.items():
                for label, tree in trees.items():
                    times.setdefault((name, label), []).append(run_once(argv, tree))
    head = " | ".join(trees)
    print(f"| command | {head} |" + (" ratio |" if len(trees) == 2 else ""))
    print("|---|" + "---|" * len(trees) + ("---|" if len(trees) == 2 else ""))
    for name in cs:
        med = [statistics.median(times[(name, label)]) for label in trees]
        ratio = f" {med[0] / med[1]:.1f}x |" if len(med) == 2 else ""
        print(f"| {name} | " + " | ".join(f"{m:.2f}" for m in med) + " |" + ratio)
    for label, tree in trees.items():
        print(f"\n`python -X importtime -c 'import sitl.cli'`, {label}, top cumulative [ms]:")
        for us, mod in importtime(tree):
            print(f"    {us / 1000:8.1f}  {mod}")


if __name__ == "__main__":
    main()
