"""Formation robustness: steady currents, and the improved follower against the paper's elsewhere.

    python benchmarks/formation_robustness.py [--seeds 6] [--workers 2]
        [--only current|regression] [--current-missions paper_lawnmower,zigzag,long_legs]
        [--improved KEY=VALUE]... [--out DIR]

Two tables (markdown), every number over seeds 1..N of full in-process simulations scored on
ground truth after the mission's settle time (metres):

1. current: the improved variant on the paper mission, ``zigzag.toml`` and ``long_legs.toml``
   (``--current-missions``) under a steady current of 0.05 and 0.1 m/s toward each of 8
   directions (N, NE, ..., NW; "toward" as a
   current is named at sea: a current toward E carries the vehicles east), and without
   current. delta_p95 (mean over the seeds), the worst abs(delta) of any seed and the change
   of the mean delta_p95 from the same mission without current; target: it grows by at
   most 0.3 m (``ok``, else ``MISS``).
2. regression: each plain mission of configs/missions/ (the ``*_improved*`` files are
   variants of the others) and sweeps around the new ones (d, speed, with and without a
   0.1 m/s current), the paper variant (the mission as it is) beside the improved one;
   target: improved <= paper on both mean delta_p95 and worst abs(delta).

The improved variant is read at run time from the role cores' tables of
configs/missions/paper_lawnmower_improved.toml (``[follower.core]`` and ``[leaders.core]``,
the one place it is written) and applied to every mission, the paper's included, as fixed
dotted overrides (``follower.core.formation.khp`` ...), changed by ``--improved KEY=VALUE``
(e.g. ``--improved follower.core.current_feedforward=off`` for the variant before a switch
went on); the missions' own ``[criteria]`` are kept (they change no number in these tables).
Each case is
a campaign of the campaign engine (``medusa-sitl sweep``: seeds 1..N, its overrides as
one-value swept keys); the campaigns run side by side in threads on one local pool of
``--workers`` processes (or one after the other in this process with ``--workers 1``),
so the pool stays busy with few seeds per case. The run folders go to a
temporary folder, removed at the end, or under ``--out DIR`` (one campaign folder per case,
named by mission, variant and a hash of its overrides; resumable). A case that appears in
both tables is run once. See benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import platform
import sys
import tempfile
import time
import tomllib
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl.campaign.engines import Engine, InProcess, outcome_of, pool_context  # noqa: E402
from sitl.campaign.grid import Param, parse_set  # noqa: E402
from sitl.campaign.jobs import Job, Outcome, run_job  # noqa: E402
from sitl.campaign.sweep import SweepSpec, run_sweep  # noqa: E402
from sitl.mission import load_mission  # noqa: E402

MISSIONS = ROOT / "configs" / "missions"
IMPROVED_FILE = MISSIONS / "paper_lawnmower_improved.toml"
PAPER, ZIGZAG, LONG_LEGS, HARSH = ("paper_lawnmower.toml", "zigzag.toml", "long_legs.toml",
                                   "harsh.toml")
CURRENT_MISSIONS = (PAPER, ZIGZAG, LONG_LEGS)  # the default of --current-missions
CURRENT_SPEEDS = (0.05, 0.1)  # m/s
DIRECTIONS = ("N", "NE", "E", "SE", "S", "SW", "W", "NW")  # toward, every 45 deg from north
P95_GROWTH_MAX = 0.3  # m: target of table 1
VARIANT_TABLES = ("follower", "leaders")  # their [<role>.core] tables make the variant
FAST_LEADERS = {"leaders.core.u_max": 1.0}  # the leaders' default surge limit is 0.7 m/s

Scalar = bool | int | float | str


# ------------------------------------------------------------------ the two variants
def flatten(table: dict, prefix: str = "") -> dict[str, Scalar]:
    """Nested TOML tables as dotted keys: ``{"a": {"b": 1}}`` gives ``{"a.b": 1}``."""
    out: dict[str, Scalar] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        elif isinstance(v, bool | int | float | str):
            out[key] = v
        else:
            raise ValueError(f"{IMPROVED_FILE.name}: {key} = {v!r}: only tables and scalars "
                             "can be applied as swept keys")
    return out


def improved_overrides() -> dict[str, Scalar]:
    """The improved variant: the role cores' tables of paper_lawnmower_improved.toml
    (``[follower.core]`` and, where it has one, ``[leaders.core]``; the file's own tables,
    not its ``extends`` chain), as dotted keys."""
    with IMPROVED_FILE.open("rb") as f:
        data = tomllib.load(f)
    out: dict[str, Scalar] = {}
    for role in VARIANT_TABLES:
        out.update(flatten(data.get(role, {}).get("core", {}), f"{role}.core."))
    if not any(k.startswith("follower.core.") for k in out):
        raise SystemExit(f"{IMPROVED_FILE}: no [follower.core] table (the improved variant)")
    return out


def current(speed: float, toward: str) -> dict[str, float]:
    """A steady current of ``speed`` [m/s] toward a compass point, as mission overrides."""
    a = math.radians(45.0 * DIRECTIONS.index(toward))
    return {"current.north": round(speed * math.cos(a), 12) + 0.0,
            "current.east": round(speed * math.sin(a), 12) + 0.0}


def at_speed(mission: str, v: float) -> dict[str, float]:
    """Formation speed ``v`` [m/s], with the mission's duration (an upper bound) raised where
    the path would take longer than it allows at that speed."""
    lm = load_mission(MISSIONS / mission)
    need = math.ceil(1.2 * lm.plan.centre_path().length / v + 120.0)
    out = {"formation.speed": v}
    if need > lm.mission.duration:
        out["duration"] = float(need)
    return out


# ------------------------------------------------------------------ running the cases
class SharedPool:
    """An engine for many campaigns at once: one pool of ``workers`` processes for the
    whole script, fed by the campaigns running side by side in threads (a case has only
    ``--seeds`` runs: one pool per case would leave workers idle at each case's end)."""

    def __init__(self, workers: int) -> None:
        self.description = f"{workers} local worker processes, shared by the cases"
        self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=pool_context())

    def __enter__(self) -> SharedPool:  # each campaign's with block: the pool outlives it
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def run(self, jobs: Sequence[Job]) -> Iterator[Outcome]:
        futures: dict[Future[Outcome], Job] = {self.pool.submit(run_job, j): j for j in jobs}
        for fut in as_completed(futures):
            yield outcome_of(fut, futures[fut])  # a lost worker: that run's failure


@dataclass
class Runner:
    """Runs each distinct case (mission, fixed overrides) once, as a campaign in ``top``;
    the campaigns run side by side in ``threads`` threads on one engine."""

    seeds: int
    top: Path
    engine: Engine
    threads: ThreadPoolExecutor
    cases: dict[tuple, Future[list[dict]]] = field(default_factory=dict)
    ran: list[int] = field(default_factory=list)  # runs each campaign ran

    def submit(self, mission: str, fixed: dict[str, Scalar],
               variant: str) -> Future[list[dict]]:
        """The metrics of seeds 1..N of a case, to come."""
        key = (mission, tuple(sorted(fixed.items())))
        if key not in self.cases:
            tag = hashlib.sha1(json.dumps(key).encode()).hexdigest()[:8]
            out = self.top / f"{Path(mission).stem}-{variant}-{tag}"
            self.cases[key] = self.threads.submit(self._campaign, mission, fixed, out)
        return self.cases[key]

    def _campaign(self, mission: str, fixed: dict[str, Scalar], out: Path) -> list[dict]:
        """Runs that could not run are reported on stderr and left out."""
        spec = SweepSpec(MISSIONS / mission, tuple(Param(k, (v,)) for k, v in fixed.items()),
                         self.seeds)
        res = run_sweep(spec, out, self.engine, progress=False)
        for r in res.records:
            if not r.metrics:
                print(f"# {mission} {r.point.run_id}: could not run: {r.error}",
                      file=sys.stderr)
        self.ran.append(res.ran)
        return [r.metrics for r in res.records if r.metrics]


def summary(res: list[dict]) -> tuple[int, float, float, float]:
    """Seeds that ran, mean delta_p95, worst delta_max, mean eps_rms (nan if none ran)."""
    if not res:
        return 0, math.nan, math.nan, math.nan
    n = len(res)
    return (n, sum(r["delta_p95"] for r in res) / n, max(r["delta_max"] for r in res),
            sum(r["eps_rms"] for r in res) / n)


def table_rule(hdr: str) -> str:
    return "|" + "|".join("-" * len(c) for c in hdr.split("|")[1:-1]) + "|"


# ------------------------------------------------------------------ table 1: current
CurrentRow = tuple[str, float, str, "Future[list[dict]]"]


def current_rows(run: Runner, imp: dict[str, Scalar],
                 missions: Sequence[str] = CURRENT_MISSIONS) -> list[CurrentRow]:
    """(mission, current speed, toward, its campaign) of every row of table 1; the first
    row of each mission is the one without current."""
    rows: list[CurrentRow] = []
    for mission in missions:
        rows.append((mission, 0.0, "-", run.submit(mission, imp, "improved")))
        for c in CURRENT_SPEEDS:
            for toward in DIRECTIONS:
                rows.append((mission, c, toward,
                             run.submit(mission, {**imp, **current(c, toward)}, "improved")))
    return rows


def current_table(rows: list[CurrentRow]) -> None:
    hdr = (f"| {'mission (improved variant)':27} | current m/s | toward | seeds | eps_rms mean |"
           f" delta_p95 mean | delta_max max | delta_p95 - no current | <= +{P95_GROWTH_MAX} m |")
    print(hdr)
    print(table_rule(hdr))
    p0 = math.nan
    for mission, c, toward, fut in rows:
        n, p95, dmax, eps = summary(fut.result())
        if c == 0.0:
            p0 = p95
        growth = p95 - p0
        verdict = "ok" if growth <= P95_GROWTH_MAX else "MISS"
        print(f"| {Path(mission).stem:27} | {c:11.2f} | {toward:6} | {n:5d} | {eps:12.2f} | "
              f"{p95:14.2f} | {dmax:13.2f} | {growth:+22.2f} | {verdict:9} |", flush=True)


# ------------------------------------------------------------------ table 2: regression
def plain_missions() -> list[str]:
    """Every mission file of configs/missions/ but the variants (``*_improved*``) and the
    process-fault scenarios of ``medusa-sitl run`` (``fault_*``, which ``simulate``
    refuses): the four of this benchmark first, then any other in name order."""
    known = [PAPER, HARSH, ZIGZAG, LONG_LEGS]
    others = sorted(p.name for p in MISSIONS.glob("*.toml")
                    if "_improved" not in p.stem and not p.stem.startswith("fault_")
                    and p.name not in known)
    return known + others


def regression_cases() -> list[tuple[str, str, dict[str, Scalar]]]:
    """(name, mission file, fixed overrides shared by both variants) of table 2."""
    cross_zz = current(0.1, "E")  # zigzag legs head 030 and 150: 60 deg off each leg
    cross_ll = current(0.1, "N")  # long_legs legs head east and west: across both
    return [
        *((Path(m).stem, m, {}) for m in plain_missions()),
        ("zigzag, d = 8 m", ZIGZAG, {"formation.d": 8.0}),
        ("zigzag, d = 8 m, 0.1 m/s toward E", ZIGZAG, {"formation.d": 8.0, **cross_zz}),
        ("zigzag, 0.3 m/s", ZIGZAG, at_speed(ZIGZAG, 0.3)),
        ("zigzag, 0.3 m/s, 0.1 m/s toward E", ZIGZAG, {**at_speed(ZIGZAG, 0.3), **cross_zz}),
        ("long_legs, d = 25 m", LONG_LEGS, {"formation.d": 25.0}),
        ("long_legs, d = 25 m, 0.1 m/s toward N", LONG_LEGS, {"formation.d": 25.0, **cross_ll}),
        ("long_legs, 0.8 m/s (*)", LONG_LEGS, {**at_speed(LONG_LEGS, 0.8), **FAST_LEADERS}),
        ("long_legs, 0.8 m/s (*), 0.1 m/s toward N", LONG_LEGS,
         {**at_speed(LONG_LEGS, 0.8), **FAST_LEADERS, **cross_ll}),
    ]


RegressionRow = tuple[str, "Future[list[dict]]", "Future[list[dict]]"]


def regression_rows(run: Runner, imp: dict[str, Scalar]) -> list[RegressionRow]:
    """(name, paper variant's campaign, improved variant's campaign) of every row."""
    return [(name, run.submit(mission, fixed, "paper"),
             run.submit(mission, {**fixed, **imp}, "improved"))
            for name, mission, fixed in regression_cases()]


def regression_table(rows: list[RegressionRow]) -> None:
    hdr = (f"| {'case':40} | seeds | delta_p95 mean paper | improved | delta_max max paper |"
           f" improved | improved <= paper |")
    print(hdr)
    print(table_rule(hdr))
    for name, paper, improved in rows:
        n_p, p95_p, max_p, _ = summary(paper.result())
        n_i, p95_i, max_i, _ = summary(improved.result())
        worse = [what for what, a, b in (("p95", p95_i, p95_p), ("max", max_i, max_p))
                 if not a <= b]
        verdict = "ok" if not worse else "MISS (" + ", ".join(worse) + ")"
        seeds = f"{n_p}" if n_p == n_i else f"{n_p}/{n_i}"
        print(f"| {name:40} | {seeds:>5} | {p95_p:20.2f} | {p95_i:8.2f} | {max_p:19.2f} | "
              f"{max_i:8.2f} | {verdict:17} |", flush=True)
    print("# (*) with the leaders' surge limit leaders.core.u_max = 1.0 m/s (default 0.7): "
          "on the turn the outer leader needs 0.93 m/s")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=6,
                   help="seeds 1..N of every case (56 cases: about 5 min per seed on 2 cores)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--only", choices=("current", "regression"), default=None,
                   help="print only this table")
    p.add_argument("--current-missions", default=",".join(Path(m).stem for m in CURRENT_MISSIONS),
                   help="comma-separated mission stems of table 1 (default: %(default)s)")
    p.add_argument("--improved", action="append", default=[], metavar="KEY=VALUE",
                   help="change the improved variant: a dotted mission key and one value "
                   "(repeatable)")
    p.add_argument("--out", type=Path, default=None,
                   help="keep the campaigns here (default: a temporary folder)")
    a = p.parse_args()
    if a.seeds < 1 or a.workers < 1:
        p.error("--seeds and --workers must be at least 1")
    cur_missions = [f"{m.strip()}.toml" for m in a.current_missions.split(",") if m.strip()]
    for m in cur_missions:
        if not (MISSIONS / m).is_file():
            p.error(f"--current-missions: no mission {MISSIONS / m}")
    imp = improved_overrides()
    for text in a.improved:
        try:
            param = parse_set(text)
        except ValueError as e:
            p.error(f"--improved: {e}")
        if len(param.values) != 1:
            p.error(f"--improved {text}: one value")
        imp[param.key] = param.values[0]
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, {a.workers} worker processes; seeds 1..{a.seeds}")
    print(f"# improved variant (from {IMPROVED_FILE.name}): "
          + ", ".join(f"{k} = {json.dumps(v)}" for k, v in imp.items()))
    t0 = time.perf_counter()
    engine: Engine = InProcess() if a.workers == 1 else SharedPool(a.workers)
    # one thread runs the cases one after the other in this process; with a pool, every
    # case is handed to it at once, in table order (the pool runs its jobs first come,
    # first served, so the rows are printed as they are done)
    threads = ThreadPoolExecutor(max_workers=1 if a.workers == 1 else 64)
    with tempfile.TemporaryDirectory(prefix="formation-robustness-") as tmp:
        run = Runner(a.seeds, a.out or Path(tmp), engine, threads)
        try:
            cur = current_rows(run, imp, cur_missions) if a.only in (None, "current") else []
            reg = regression_rows(run, imp) if a.only in (None, "regression") else []
            if cur:
                print()
                current_table(cur)
            if reg:
                print()
                regression_table(reg)
        finally:
            if isinstance(engine, SharedPool):
                engine.pool.shutdown(cancel_futures=True)
            threads.shutdown(cancel_futures=True)
    print(f"# {sum(run.ran)} simulations run, {time.perf_counter() - t0:.0f} s wall in all; "
          "metres, after each mission's settle time, from ground truth")


if __name__ == "__main__":
    main()
