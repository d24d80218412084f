"""Formation accuracy over many seeds: the paper's variant and ours side by side.

    python benchmarks/formation_accuracy.py [--workers 2] [--paper-seeds 20]
        [--harsh-seeds 100] [--frame-loss-seeds 20] [--random-seeds 100] [--out DIR]

Each case is a campaign of the campaign engine (``medusa-sitl sweep``, seeds 1..N, its
fixed overrides as one-value swept keys) on a local pool of ``--workers`` processes: every
run a full in-process simulation scored on ground truth after the mission's settle time.
Prints one table; see benchmarks/README.md. The run folders go to a temporary folder,
removed at the end, or under ``--out DIR`` (one campaign folder per case, resumable).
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

from sitl.campaign.engines import Engine, InProcess, LocalPool  # noqa: E402
from sitl.campaign.grid import Param  # noqa: E402
from sitl.campaign.sweep import SweepSpec, run_sweep  # noqa: E402

MISSIONS = ROOT / "configs" / "missions"
RANDOM_START = {"follower.start.random_offset_max": 10.0,
                "follower.start.random_heading_max_deg": 60.0}
FRAME_LOSS_40 = {"channel.loss_prob": 0.4}


def cases(a: argparse.Namespace) -> list[tuple[str, str, dict, int]]:
    """(name, mission file, fixed dotted overrides, seeds) of every case of the table.

    "improved" is the improved variant as shipped (joint estimator, path heading
    piggybacked); "improved, filters" the same with the per-leader range filters and the
    compass heading of the previous release (harsh_improved_filters.toml and its overrides).
    """
    filters = {"follower.core.estimator": "ranges", "follower.core.formation_heading": "filter",
               "follower.core.current_feedforward": "off", "leaders.core.piggyback": "heading",
               "leaders.core.speed_over_ground": False}
    return [
        ("paper mission, paper variant", "paper_lawnmower.toml", {}, a.paper_seeds),
        ("paper mission, improved, filters", "paper_lawnmower_improved.toml", filters,
         a.paper_seeds),
        ("paper mission, improved", "paper_lawnmower_improved.toml", {}, a.paper_seeds),
        ("harsh (40 % range loss), paper variant", "harsh.toml", {}, a.harsh_seeds),
        ("harsh (40 % range loss), improved, filters", "harsh_improved_filters.toml", {},
         a.harsh_seeds),
        ("harsh (40 % range loss), improved", "harsh_improved.toml", {}, a.harsh_seeds),
        ("harsh, 40 % frame loss, improved, filters", "harsh_improved_filters.toml",
         FRAME_LOSS_40, a.frame_loss_seeds),
        ("harsh, 40 % frame loss, improved", "harsh_improved.toml", FRAME_LOSS_40,
         a.frame_loss_seeds),
        ("random start <=10 m, +-60 deg, paper variant", "paper_lawnmower.toml", RANDOM_START,
         a.random_seeds),
        ("random start <=10 m, +-60 deg, improved", "paper_lawnmower_improved.toml",
         RANDOM_START, a.random_seeds),
    ]


def case_metrics(mission: str, fixed: dict, n: int, out: Path, engine: Engine) -> list[dict]:
    """The metrics of seeds 1..n of one case (a campaign in ``out``); runs that could not
    run are reported on stderr and left out."""
    spec = SweepSpec(MISSIONS / mission, tuple(Param(k, (v,)) for k, v in fixed.items()), n)
    res = run_sweep(spec, out, engine, progress=False)
    for r in res.records:
        if not r.metrics:
            print(f"# {r.point.run_id}: could not run: {r.error}", file=sys.stderr)
    return [r.metrics for r in res.records if r.metrics]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--paper-seeds", type=int, default=20)
    p.add_argument("--harsh-seeds", type=int, default=100)
    p.add_argument("--frame-loss-seeds", type=int, default=20)
    p.add_argument("--random-seeds", type=int, default=100)
    p.add_argument("--out", type=Path, default=None,
                   help="keep the campaigns here (default: a temporary folder)")
    a = p.parse_args()
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, {a.workers} worker processes")
    hdr = (f"| {'case':47} | seeds | eps_rms mean/max | eps_max max | delta_p95 mean/max | "
           f"delta_max max | delta_max < 4 m | eps, delta <= 3 m | ranges ok | converged | "
           f"following |")
    print(hdr)
    print("|" + "|".join("-" * (len(c)) for c in hdr.split("|")[1:-1]) + "|")
    t0 = time.perf_counter()
    engine = InProcess() if a.workers == 1 else LocalPool(a.workers)
    with tempfile.TemporaryDirectory(prefix="formation-accuracy-") as tmp:
        top = a.out or Path(tmp)
        for i, (name, mission, ov, n) in enumerate(cases(a)):
            if n <= 0:
                continue
            res = case_metrics(mission, ov, n, top / f"{i + 1}-{Path(mission).stem}", engine)
            n = len(res)

            def col(k, res=res):
                return [r[k] for r in res]

            ok = sum(col("ranges_ok")) / max(1, sum(col("ranges_requested")))
            eps_rms = col("eps_rms")
            print(
                f"| {name:47} | {n:5d} | {sum(eps_rms) / n:6.2f} / {max(eps_rms):6.2f}"
                f" | {max(col('eps_max')):11.2f} | {sum(col('delta_p95')) / n:7.2f} / "
                f"{max(col('delta_p95')):8.2f} | {max(col('delta_max')):13.2f} | "
                f"{sum(d < 4.0 for d in col('delta_max')):8d}/{n:<6d} | "
                f"{sum(max(r['eps_max'], r['delta_max']) <= 3.0 for r in res):10d}/{n:<6d} | "
                f"{ok:9.0%} | "
                f"{sum(col('converged')):4d}/{n:<4d} | {sum(col('following')):4d}/{n:<4d} |",
                flush=True,
            )
    print(f"# {time.perf_counter() - t0:.0f} s wall in all; metres, after the 60 s settle time, "
          "from ground truth")


if __name__ == "__main__":
    main()
