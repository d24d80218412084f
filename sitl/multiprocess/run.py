"""Multi-process SITL: the world and three ``medusa-onboard`` daemons as real subprocesses.

``medusa-sitl run MISSION.toml --out DIR [--seed N] [--realtime | --speed X]
[--port-base B]`` starts ``python -m sitl.multiprocess.world_process`` and, once it is
listening, one daemon per vehicle (``configs/vehicles/{follower,leader2,leader3}.toml``,
profile ``sim``, the same mission file for the plan). Lockstep by default (as fast as the processes
answer); ``--realtime`` / ``--speed X`` pace the world by the wall clock. Every child runs
in its own process group and is stopped on success, failure and Ctrl-C (SIGTERM, then
SIGKILL after a grace period): no orphans, no ports left bound. The run folder gets each
process's log, the daemons' ``.tlog`` files, the same ``metrics.json``, ``truth.csv``,
``estimates.csv``, ``ranges.csv`` and figures as ``medusa-sitl simulate``; same exit codes.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from medusa_onboard.roles.follower import ESTIMATE_COLUMNS
from sitl.mission import LoadedMission
from sitl.results.scoring import RANGE_COLUMNS, RunResult, fill_true_ranges, score

VEHICLE_CONFIGS = ("follower.toml", "leader2.toml", "leader3.toml")  # sysids 1, 2, 3
EXIT_LINK = 4


class Child:
    """A subprocess in its own session, with its output in a log file."""

    def __init__(self, name: str, argv: list[str], log: Path, stdout_pipe: bool = False):
        self.name = name
        self.log = log.open("wb")
        self.proc = subprocess.Popen(
            argv, stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE if stdout_pipe else self.log, stderr=self.log,
            start_new_session=True,
        )

    def stop(self, grace: float = 10.0) -> int | None:
        """SIGTERM the process group, SIGKILL it after ``grace`` seconds."""
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(grace)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self.log.close()
        return self.proc.returncode


def _watch(world: Child, daemons: list[Child], failed: list[str]) -> None:
    """Stop the world as soon as a daemon dies: nothing would answer it any more."""
    while world.proc.poll() is None:
        for d in daemons:
            code = d.proc.poll()
            if code is not None:
                failed.append(f"{d.name} exited with code {code}")
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(world.proc.pid, signal.SIGTERM)
                return
        time.sleep(0.2)


def _read_csv(path: Path, columns: list[str]) -> np.ndarray:
    dtype = [(c, "f8") for c in columns]
    if not path.exists() or path.stat().st_size == 0:
        return np.zeros(0, dtype=dtype)
    raw = np.genfromtxt(path, delimiter=",", names=True, ndmin=1)
    out = np.zeros(len(raw), dtype=dtype)
    for c in columns:
        out[c] = raw[c] if c in (raw.dtype.names or ()) else np.nan
    return out


def collect(lm: LoadedMission, out: Path, wall: float) -> RunResult:
    """Read what the processes wrote and score it like ``simulate`` does."""
    from sitl.world import TRUTH_COLUMNS

    truth = _read_csv(out / "truth.csv", TRUTH_COLUMNS)
    est = _read_csv(out / "logs" / "estimates.csv", ESTIMATE_COLUMNS)
    ranges = _read_csv(out / "logs" / "ranges.csv", RANGE_COLUMNS)
    fill_true_ranges(ranges, truth)
    headings = [(r["t"], int(r["leader"]), r["heading"]) for r in ranges]
    res = RunResult(truth=truth, estimates=est, ranges=ranges, headings=headings)
    world = json.loads((out / "world.json").read_text())
    res.metrics = score(
        res, lm, wall,
        ranges_requested=world["pings_sent"],
        ranges_timeout=max(0, world["pings_sent"] - len(ranges)),
        late_transmissions=world["late_transmissions"],
        radio_sent=world["radio_sent"],
        radio_lost=world["radio_lost"],
    )
    return res


def run_mission(lm: LoadedMission, out: Path, seed: int, port_base: int, speed: float,
                vehicles_dir: Path, progress: bool = True) -> RunResult:
    """Start the world and the daemons, wait for the end, stop everything, score."""
    out.mkdir(parents=True, exist_ok=True)
    logs = out / "logs"
    if logs.exists():  # the daemons append to their logs: start this run's from empty
        shutil.rmtree(logs)
    logs.mkdir()
    py = sys.executable
    children: list[Child] = []
    wall0 = time.perf_counter()
    m = lm.mission
    try:
        world = Child("world", [py, "-m", "sitl.multiprocess.world_process", str(lm.file),
                                "--out", str(out),
                                "--seed", str(seed), "--port-base", str(port_base),
                                "--speed", str(speed)],
                      logs / "world.log", stdout_pipe=True)
        children.append(world)
        line = world.proc.stdout.readline().decode().strip()
        if line != "ready":
            raise RuntimeError(f"the world did not start (see {logs / 'world.log'})")
        for cfg in VEHICLE_CONFIGS:
            name = Path(cfg).stem
            children.append(Child(name, [
                py, "-m", "medusa_onboard.daemon", "--config", str(vehicles_dir / cfg),
                "--profile", "sim", "--mission", str(lm.file), "--port-base", str(port_base),
                "--log-dir", str(logs)], logs / f"{name}.stderr.log"))
        failed: list[str] = []
        watcher = threading.Thread(target=_watch, args=(world, children[1:], failed), daemon=True)
        watcher.start()
        with tqdm(total=round(m.duration), unit="sim s", disable=not progress, file=sys.stderr,
                  desc=f"{m.name} seed {seed} (SITL)") as bar:
            for raw in world.proc.stdout:
                parts = raw.decode().split()
                if len(parts) == 2 and parts[0] in ("t", "done"):
                    bar.update(float(parts[1]) - bar.n)
        code = world.proc.wait()
        if failed:
            raise RuntimeError(f"{failed[0]} (see its log in {logs})")
        if code != 0:
            raise RuntimeError(f"the world exited with code {code} (see {logs / 'world.log'})")
    finally:
        for c in reversed(children):  # daemons first: they zero thrust and flush their logs
            c.stop()
    return collect(lm, out, time.perf_counter() - wall0)
