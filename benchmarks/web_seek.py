"""The replay's seek: how long ``medusa-monitor web --replay`` takes to open a log and to
move its slider, in this tree and in others (e.g. a worktree of main) side by side.

    python benchmarks/web_seek.py [--hours 1] [--repeat 2] [--tree PATH ...]

A synthetic ``--hours`` h .tlog of the three vehicles (``tests/test_monitor_io``'s run: 2
Hz telemetry, moving 0.5 m/s east) is written once; then, for each tree (this one first,
then each ``--tree``), interleaved ``--repeat`` times, a child Python with that tree on its
path and pinned to one core (``taskset -c 1`` when there is one) opens it in a
:class:`~medusa_onboard.monitor.web.station.Station` (no network, no page) and times, one
after the other: the load (reading the file), the seek to the end (the whole log played:
where checkpoints are taken), then back to 50 %, back to 25 %, forward to 90 % and back to
10 %, each with the state a new page is sent then; with the checkpoints held and the
process's peak RSS. Each figure is the median over the repeats; the ratio is the tree's
time over the first tree's.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STEPS = [("seek to the end", 1.0), ("back to 50 %", 0.5), ("back to 25 %", 0.25),
         ("forward to 90 %", 0.9), ("back to 10 %", 0.1)]

CHILD = r"""
import json, resource, sys, time
from pathlib import Path
from medusa_onboard.monitor.web.replay import ReplayPlayer
from medusa_onboard.monitor.web.station import PageCursor, Station
path, steps = Path(sys.argv[1]), json.loads(sys.argv[2])
t0 = time.perf_counter()
player = ReplayPlayer(path, clock=lambda: 0.0)
st = Station(player)
out = {"load": time.perf_counter() - t0}
for name, frac in steps:
    t = player.t0 + frac * (player.t_end - player.t0)
    t0 = time.perf_counter()
    ans = st.handle(json.dumps({"type": "seek", "t": t}))
    assert ans["type"] == "replay", ans
    st.view(PageCursor())  # what a page is sent then
    out[name] = time.perf_counter() - t0
cps = getattr(st, "checkpoints", None)
out["checkpoints"] = len(cps) if cps is not None else 0
out["rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps(out))
"""


def run_child(tree: Path, tlog: Path) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    pin = ["taskset", "-c", "1"] if shutil.which("taskset") and (os.cpu_count() or 1) > 1 \
        else []
    steps = json.dumps(STEPS)
    p = subprocess.run([*pin, sys.executable, "-c", CHILD, str(tlog), steps], env=env,
                       capture_output=True, text=True, check=True, cwd=tree)
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0, help="length of the synthetic log")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--tree", type=Path, action="append", default=[],
                    help="another checkout to time beside this one (e.g. ../wt-base)")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT / "tests"))
    sys.path.insert(0, str(ROOT))
    from test_monitor_io import _write_run  # the tests' synthetic run

    trees = [ROOT, *(t.resolve() for t in args.tree)]
    work = Path(tempfile.mkdtemp(prefix="web_seek_"))
    tlog = work / "long.tlog"
    _write_run(tlog, int(args.hours * 3600))
    runs: dict[Path, list[dict[str, float]]] = {t: [] for t in trees}
    for _ in range(args.repeat):
        for tree in trees:  # interleaved: the machine's load shared alike
            runs[tree].append(run_child(tree, tlog))
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; {args.hours:g} h synthetic log "
          f"({tlog.stat().st_size / 2**20:.0f} MB), median of {args.repeat}, one core")
    cols = ["load", *(name for name, _ in STEPS)]
    print("| tree | " + " | ".join(f"{c} [s]" for c in cols) + " | checkpoints | peak RSS [MB] |")
    print("|---|" + "---|" * (len(cols) + 2))
    base = {c: statistics.median(r[c] for r in runs[trees[0]]) for c in cols}
    for tree in trees:
        med = {c: statistics.median(r[c] for r in runs[tree]) for c in [*cols, "rss_mb"]}
        cells = [f"{med[c]:.2f}" + ("" if tree == trees[0] else f" ({med[c] / base[c]:.2f}x)")
                 for c in cols]
        print(f"| {tree.name} | " + " | ".join(cells) +
              f" | {runs[tree][-1]['checkpoints']} | {med['rss_mb']:.0f} |")
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
