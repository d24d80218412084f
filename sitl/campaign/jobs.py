"""One run of a campaign as a picklable job, and what it sends back.

A :class:`Job` carries the run's whole mission (its merged, validated tables, exactly what
its ``mission.toml`` holds), so the process that runs it, a local worker or a Dask worker
on another machine, needs this package installed but neither the mission files nor the
output folder: :func:`run_job` simulates the mission in process
(:class:`sitl.simulate.Simulation`), records the verdict on the pass criteria and writes the
run folder with the one writer of run folders (:func:`sitl.results.outputs.write_run`) into
a temporary folder, then returns the folder's files as bytes. The campaign writes them where
they belong (:mod:`sitl.campaign.sweep`), so one process owns ``DIR``.
"""

from __future__ import annotations

import tempfile
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from sitl.mission import mission_from_tables
from sitl.results.metrics import record_verdict
from sitl.results.outputs import MISSION_FILE, write_run
from sitl.simulate import Simulation

METRICS_FILE = "metrics.json"
TRUTH_FILE = "truth.csv"
ERROR_FILE = "error.txt"
"""Kept in the folder of a run that raised: the traceback (no ``metrics.json``, so a later
invocation runs it again)."""


@dataclass(frozen=True)
class Job:
    """One run to do: ``data`` are the run's mission tables (``LoadedMission.data``, the
    ``extends`` chain merged, the swept values and the seed in), ``file`` the mission file
    they came from (named in the run's ``mission.toml``)."""

    run_id: str
    data: dict
    file: str
    figures: bool = False


@dataclass
class Outcome:
    """What a job sends back: the files of its run folder (name to contents) and, when it
    did not finish, ``error`` (one line) and ``detail`` (the traceback)."""

    run_id: str
    files: dict[str, bytes] = field(default_factory=dict)
    error: str = ""
    detail: str = ""

    @property
    def finished(self) -> bool:
        """The run went to its end and was scored (its ``metrics.json`` is among the files)."""
        return not self.error and METRICS_FILE in self.files


def failed(run_id: str, exc: BaseException, files: dict[str, bytes] | None = None) -> Outcome:
    """The outcome of a run that raised ``exc`` (in the job, or in the engine running it)."""
    detail = "".join(traceback.format_exception(exc))
    return Outcome(run_id, dict(files or {}), f"{type(exc).__name__}: {exc}", detail)


def run_job(job: Job) -> Outcome:
    """Simulate, judge and write one run; never raises for a failure of the run itself
    (it is reported in the outcome, with the run's ``mission.toml`` and ``error.txt``)."""
    files: dict[str, bytes] = {}
    try:
        lm = mission_from_tables(job.data, job.file)
        files[MISSION_FILE] = lm.resolved_toml().encode("utf-8")
        res = Simulation(lm).run()
        record_verdict(res.metrics, lm.mission)
        with tempfile.TemporaryDirectory(prefix="medusa-run-") as tmp:
            write_run(res, lm, Path(tmp), figures=job.figures)
            return Outcome(job.run_id, {p.name: p.read_bytes()
                                        for p in sorted(Path(tmp).iterdir()) if p.is_file()})
    except Exception as e:  # a run that fails is a result of the campaign, not its end
        out = failed(job.run_id, e, files)
        out.files[ERROR_FILE] = out.detail.encode("utf-8")
        return out
