"""Campaign speed: the same sweep in one process, on the local pool and on a Dask cluster.

    python benchmarks/sweep_speed.py [--seeds 200] [--workers 2] [--out DIR]

Runs the paper mission (``configs/missions/paper_lawnmower.toml``) for seeds 1..N, figures
off, three times with the campaign engine of ``medusa-sitl sweep``: in this process
(``--workers 1``), on the local pool of ``--workers`` processes, and on a
``dask.distributed.LocalCluster`` of ``--workers`` worker processes with one thread each
(loopback), and prints the wall time of each campaign (grid, runs, run folders, report),
the speed-up over one process, and whether each ``runs.csv`` equals the one-process one
with the wall-time columns left out. The cluster's start-up is timed apart. Run folders go
to a temporary folder (removed at the end) or to fresh subfolders of ``--out DIR``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl.campaign.engines import DaskCluster, Engine, InProcess, LocalPool  # noqa: E402
from sitl.campaign.report import RUNS_CSV, WALL_TIME_COLUMNS, read_runs_csv  # noqa: E402
from sitl.campaign.sweep import SweepResult, SweepSpec, run_sweep  # noqa: E402

MISSION = ROOT / "configs" / "missions" / "paper_lawnmower.toml"


def timed(spec: SweepSpec, out: Path, engine: Engine) -> SweepResult:
    """One campaign into ``out``, which must not hold an earlier one (nothing is reused)."""
    if out.exists():
        sys.exit(f"{out} exists: give an --out whose engine folders are new")
    res = run_sweep(spec, out, engine, progress=False)
    assert res.reused == 0
    return res


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=200, help="seeds 1..N of the paper mission")
    p.add_argument("--workers", type=int, default=2, help="pool and cluster worker processes")
    p.add_argument("--out", type=Path, default=None,
                   help="keep the three campaigns here (default: a temporary folder)")
    a = p.parse_args()
    spec = SweepSpec(MISSION, (), a.seeds)
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; {MISSION.name}, seeds 1..{a.seeds}, figures off")
    with tempfile.TemporaryDirectory(prefix="sweep-speed-") as tmp:
        top = a.out or Path(tmp)
        rows: list[tuple[str, int, SweepResult]] = []
        rows.append(("one process", 1, timed(spec, top / "one_process", InProcess())))
        rows.append(("local pool", a.workers,
                     timed(spec, top / "local_pool", LocalPool(a.workers))))
        from distributed import LocalCluster

        t0 = time.perf_counter()
        with LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True,
                          host="127.0.0.1", dashboard_address="127.0.0.1:0") as cluster:
            started = time.perf_counter() - t0
            rows.append((f"Dask LocalCluster ({started:.1f} s to start)", a.workers,
                         timed(spec, top / "dask", DaskCluster(cluster.scheduler_address))))
        ref = read_runs_csv(top / "one_process" / RUNS_CSV)
        print(f"| engine | worker processes | runs | passed | wall s | s per run | speed-up | "
              f"runs.csv equal to one process's (without {', '.join(WALL_TIME_COLUMNS)}) |")
        print("|---|---|---|---|---|---|---|---|")
        base = rows[0][2].wall_seconds
        for name, workers, res in rows:
            same = read_runs_csv(res.out / RUNS_CSV) == ref
            n = len(res.records)
            print(f"| {name} | {workers} | {n} | {sum(r.status == 'passed' for r in res.records)}"
                  f" | {res.wall_seconds:.0f} | {res.wall_seconds / n:.2f} | "
                  f"{base / res.wall_seconds:.2f}x | {'yes' if same else 'NO'} |", flush=True)


if __name__ == "__main__":
    main()
