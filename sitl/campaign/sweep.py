"""A campaign: every run of a sweep's grid, on an engine, resumable, with its report.

    DIR/runs.csv, DIR/summary.md, DIR/plot_<metric>_vs_<key>.png
    DIR/runs/<run id>/   mission.toml, metrics.json, truth.csv, estimates.csv, ranges.csv
                         (figures with ``figures``; error.txt instead of metrics for a run
                         that raised)

One mission file, or several: with two or more, the mission is one more swept key,
``mission``, first in the grid, whose values are the files' stems
(:func:`sitl.campaign.grid.mission_param`), so ``runs.csv`` has a ``mission`` column,
``summary.md`` a row per mission and parameter set, and each plot a curve per mission. With
one file there is no such key: the runs, their ids and every table are those of a sweep of
that file alone (an older campaign folder resumes).

Before any run: every mission file is loaded as it is (a configuration error there ends the
campaign), every swept key is checked against the keys of every mission (the error names
the file when there are several), and each run's mission is loaded with its values and seed
(a configuration error of one run, such as ``formation.d = -1``, is that run's failure,
recorded in ``runs.csv`` with status ``error``; the others run).

Resume: a run whose folder ``DIR/runs/<id>/`` holds a readable ``metrics.json`` and a
``mission.toml`` equal, table for table, to the run's mission now (and figures if they are
asked for) is not run again; anything else in that folder is replaced. A run's folder is
written under a temporary name and renamed when whole, so an interrupted campaign leaves no
half folder that looks done. Folders of runs not in the grid are left alone and not listed.

Each run's ``mission.toml`` is the resolved mission it ran (the engine runs exactly those
tables), so ``medusa-sitl simulate DIR/runs/<id>/mission.toml --out X`` repeats it alone,
``truth.csv`` byte for byte.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path

from medusa_onboard.common.config import ConfigError
from sitl.campaign.engines import Engine
from sitl.campaign.grid import (
    GridError,
    Param,
    RunPoint,
    check_sets,
    expand,
    mission_files,
    mission_param,
    numeric_params,
)
from sitl.campaign.jobs import ERROR_FILE, METRICS_FILE, TRUTH_FILE, Job, Outcome
from sitl.campaign.report import (
    RUNS_CSV,
    STATUS_ERROR,
    STATUS_FAILED,
    STATUS_PASSED,
    SUMMARY_MD,
    RunRecord,
    write_runs_csv,
    write_summary,
)
from sitl.mission import LoadedMission, load_mission
from sitl.results.outputs import MISSION_FILE

RUNS_DIR = "runs"
PLOT_TITLE_MISSIONS = 3
"""Up to this many missions a plot's title names them all, beyond it counts them."""


@dataclass(frozen=True)
class SweepSpec:
    """What to run: the mission file, or a tuple of them (two or more make the swept key
    ``mission``, see the module docstring; a tuple of one is that file alone), the swept
    keys and values, ``n_seeds`` seeds (1 .. n_seeds) for each parameter set, and whether
    run folders get figures."""

    mission: Path | tuple[Path, ...]
    params: tuple[Param, ...] = ()
    n_seeds: int = 1
    figures: bool = False

    @property
    def missions(self) -> tuple[Path, ...]:
        """The mission files, in the order given."""
        if isinstance(self.mission, str | PathLike):
            return (Path(self.mission),)
        return tuple(map(Path, self.mission))

    @property
    def grid(self) -> tuple[Param, ...]:
        """The swept keys of the grid: ``mission`` first when there are several files,
        then :attr:`params`."""
        m = mission_param(self.missions)
        return self.params if m is None else (m, *self.params)

    def points(self) -> list[RunPoint]:
        """Every run, in grid order (:func:`sitl.campaign.grid.expand`)."""
        return expand(self.grid, self.n_seeds)

    def mission_of(self, point: RunPoint) -> Path:
        """The mission file of a run of the grid."""
        files = mission_files(self.missions)
        return files[point.mission] if point.mission is not None else self.missions[0]


@dataclass
class SweepResult:
    """A finished campaign: its records in grid order, where it ran, how long it took."""

    spec: SweepSpec
    out: Path
    title: str
    engine: str
    records: list[RunRecord] = field(default_factory=list)
    plots: list[Path] = field(default_factory=list)
    ran: int = 0  # runs this invocation handed to the engine
    wall_seconds: float = 0.0

    def count(self, status: str) -> int:
        """How many runs ended with ``status``."""
        return sum(r.status == status for r in self.records)

    @property
    def reused(self) -> int:
        """How many runs were taken from an earlier invocation."""
        return sum(r.reused for r in self.records)

    @property
    def all_passed(self) -> bool:
        """Every run ran and passed its mission's criteria."""
        return all(r.status == STATUS_PASSED for r in self.records)


# ------------------------------------------------------------------ checks before any run
def _mission_keys(lm: LoadedMission) -> dict:
    """Every key a mission can set, as nested tables of its values: the mission's own
    tables, with the role cores' whole configurations under ``follower.core`` and
    ``leaders.core``."""
    tables = lm.mission.model_dump()
    tables["follower"]["core"] = lm.follower.model_dump()
    tables["leaders"]["core"] = lm.leader.model_dump()
    return tables


def _walk(tables: dict, key: str, flag: str) -> str | None:
    """Follow dotted ``key`` through a mission's ``tables`` to a value (GridError, starting
    with ``flag``, where it does not lead to one); the dotted name of the optional table on
    the way that the mission does not use (null: its keys cannot be told), else None."""
    here: object = tables
    done: list[str] = []
    for part in key.split("."):
        if here is None:
            return ".".join(done)
        if not isinstance(here, dict):
            raise GridError(f"{flag} {'.'.join(done)} is a value, not a table")
        if part not in here:
            where = ".".join(done) or "the mission"
            raise GridError(f"{flag} {where} has no key {part!r} (it has "
                            f"{', '.join(sorted(here))})")
        here = here[part]
        done.append(part)
    if isinstance(here, dict):
        raise GridError(f"{flag} is a table; set one of its keys ({', '.join(sorted(here))})")
    return None


def check_keys(lm: LoadedMission, params: Sequence[Param],
               name_file: bool = False) -> dict[str, str]:
    """Every swept key names a value of the mission (not a table, not a typo); a key under
    an optional table the mission does not use cannot be told and passes. Returns those
    keys and the table (``{"path.lawnmower.legs": "path.lawnmower"}``). ``name_file``: the
    error names the mission file (a sweep of several)."""
    tables = _mission_keys(lm)
    unused: dict[str, str] = {}
    for p in params:
        table = _walk(tables, p.key, f"--set {p.key}: {lm.file}:" if name_file
                      else f"--set {p.key}:")
        if table is not None:
            unused[p.key] = table
    return unused


def load_bases(spec: SweepSpec) -> list[LoadedMission]:
    """Every mission file of ``spec`` loaded as it is, each checked against every swept
    key (raises ConfigError or GridError, before any run). With several, a key under an
    optional table that one mission does not use and another does (``path.lawnmower.*``
    with a mission of ``path.segments``) is refused, naming the file without it."""
    check_sets(spec.params)
    mission_files(spec.missions)  # no two with the same stem
    bases = [load_mission(path) for path in spec.missions]
    unused = [check_keys(lm, spec.params, name_file=len(bases) > 1) for lm in bases]
    for p in spec.params:
        without = [(lm, u[p.key]) for lm, u in zip(bases, unused, strict=True) if p.key in u]
        if without and len(without) < len(bases):
            lm, table = without[0]
            has = next(b for b, u in zip(bases, unused, strict=True) if p.key not in u)
            raise GridError(f"--set {p.key}: {lm.file}: has no key {p.key} (it does not use "
                            f"{table}, which {has.file} does)")
    return bases


def titles(spec: SweepSpec, bases: Sequence[LoadedMission]) -> tuple[str, str]:
    """The campaign's title (each mission's name and file: ``summary.md``, the command's
    summary line) and its short form for plot titles and the progress bar: the mission's
    name, or with several files ``missions`` and their stems (the ``mission`` values the
    legends show), counted beyond :data:`PLOT_TITLE_MISSIONS`."""
    long = ", ".join(f"{lm.mission.name} ({path})"
                     for lm, path in zip(bases, spec.missions, strict=True))
    stems = list(mission_files(spec.missions))
    if len(stems) == 1:
        return long, bases[0].mission.name
    if len(stems) > PLOT_TITLE_MISSIONS:
        return long, f"{len(stems)} missions"
    return long, "missions " + ", ".join(stems)


# ------------------------------------------------------------------ run folders
def _reusable(folder: Path, lm: LoadedMission, figures: bool) -> dict | None:
    """The metrics of a complete earlier run of exactly this mission in ``folder``."""
    try:
        metrics = json.loads((folder / METRICS_FILE).read_text(encoding="utf-8"))
        same = tomllib.loads((folder / MISSION_FILE).read_text(encoding="utf-8")) == lm.data
    except (OSError, ValueError):  # missing, unreadable, not JSON or TOML
        return None
    if not (same and isinstance(metrics, dict) and "passed" in metrics
            and (folder / TRUTH_FILE).is_file()):
        return None
    if figures and not any(folder.glob("fig_*.png")):
        return None
    return metrics


def _store(runs: Path, outcome: Outcome) -> None:
    """Write a run's folder under a temporary name, then put it in place whole."""
    if not outcome.files:
        return
    final = runs / outcome.run_id
    part = runs / f".{outcome.run_id}.partial"
    if part.exists():
        shutil.rmtree(part)
    part.mkdir(parents=True)
    for name, data in outcome.files.items():
        (part / name).write_bytes(data)
    if final.exists():
        shutil.rmtree(final)
    part.rename(final)


def _record(point: RunPoint, outcome: Outcome) -> RunRecord:
    if not outcome.finished:
        return RunRecord(point, STATUS_ERROR, outcome.error or "no metrics")
    metrics = json.loads(outcome.files[METRICS_FILE])  # what the folder keeps, exactly
    return RunRecord(point, STATUS_PASSED if metrics["passed"] else STATUS_FAILED,
                     metrics=metrics)


def _one_line(text: str) -> str:
    return " ".join(text.split())


# ------------------------------------------------------------------ the campaign
def _plan(spec: SweepSpec, points: Sequence[RunPoint],
          runs: Path) -> tuple[dict[str, RunRecord], list[Job]]:
    """Each run's mission loaded with its values and seed: the records of the runs that
    cannot run (configuration errors) or are done already, and the jobs of the others."""
    records: dict[str, RunRecord] = {}
    jobs: list[Job] = []
    for pt in points:
        rid = pt.run_id
        try:
            lm = load_mission(spec.mission_of(pt), seed=pt.seed, overrides=pt.overrides)
        except ConfigError as e:
            records[rid] = RunRecord(pt, STATUS_ERROR, _one_line(f"configuration error: {e}"))
            print(f"medusa-sitl: run {rid}: {records[rid].error}", file=sys.stderr)
            continue
        done = _reusable(runs / rid, lm, spec.figures)
        if done is not None:
            records[rid] = RunRecord(pt, STATUS_PASSED if done["passed"] else STATUS_FAILED,
                                     metrics=done, reused=True)
        else:
            jobs.append(Job(rid, lm.data, str(lm.file), spec.figures))
    return records, jobs


def _execute(engine: Engine, jobs: Sequence[Job], points: Sequence[RunPoint], runs: Path,
             records: dict[str, RunRecord], desc: str, progress: bool) -> None:
    """Run ``jobs`` on ``engine``, writing each run's folder and record as it finishes."""
    from tqdm import tqdm

    by_id = {pt.run_id: pt for pt in points}
    with engine, tqdm(total=len(points), initial=len(points) - len(jobs), unit="run",
                      desc=desc, file=sys.stderr, disable=not progress) as bar:
        errors = 0
        for outcome in engine.run(jobs):
            _store(runs, outcome)
            rec = records[outcome.run_id] = _record(by_id[outcome.run_id], outcome)
            if rec.status == STATUS_ERROR:
                errors += 1
                where = (f" (traceback: {runs / outcome.run_id / ERROR_FILE})"
                         if ERROR_FILE in outcome.files else "")
                bar.write(f"medusa-sitl: run {outcome.run_id}: {_one_line(rec.error)}{where}",
                          file=sys.stderr)
                bar.set_postfix(errors=errors)
            bar.update(1)


def run_sweep(spec: SweepSpec, out: Path, engine: Engine, progress: bool = True) -> SweepResult:
    """Run every run of ``spec`` not already done in ``out`` on ``engine``; write the run
    folders as they finish, then ``runs.csv``, ``summary.md`` and the plots.

    Raises :class:`~medusa_onboard.common.config.ConfigError` (a mission file itself),
    :class:`~sitl.campaign.grid.GridError` (swept keys, mission files with the same stem) and
    :class:`~sitl.campaign.engines.EngineError` (the engine cannot start), all before any
    run. ``progress``: a bar over the runs on stderr (runs that fail are reported there
    either way).
    """
    t0 = time.perf_counter()
    bases = load_bases(spec)
    grid = spec.grid
    points = spec.points()
    title, short = titles(spec, bases)
    runs = out / RUNS_DIR
    records, jobs = _plan(spec, points, runs)
    if jobs:
        _execute(engine, jobs, points, runs, records, f"sweep {short}", progress)
    result = SweepResult(spec, out, title, engine.description,
                         [records[pt.run_id] for pt in points], ran=len(jobs))
    out.mkdir(parents=True, exist_ok=True)
    write_runs_csv(out / RUNS_CSV, grid, result.records)
    write_summary(out / SUMMARY_MD, title, grid, spec.n_seeds, result.records)
    if numeric_params(grid):
        from sitl.campaign.plots import write_plots  # matplotlib only when there are plots

        result.plots = write_plots(out, grid, result.records, short)
    result.wall_seconds = time.perf_counter() - t0
    return result
