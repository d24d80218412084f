"""Multi-process SITL: the world and three ``medusa-onboard`` daemons as real subprocesses.

``medusa-sitl run MISSION.toml --out DIR [--seed N] [--realtime | --speed X]
[--port-base B] [--gcs-port P]`` writes the resolved mission into ``DIR/mission.toml``
(``sitl.results.outputs.write_mission``), starts ``python -m sitl.multiprocess.world_process``
on it and, once the world is listening, one daemon per vehicle
(``configs/vehicles/{follower,leader2,leader3}.toml``, profile ``sim``, that same file for
the plan, GCS telemetry to ``127.0.0.1:P``). Lockstep by default (as fast as the processes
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
from collections.abc import Callable
from pathlib import Path

import numpy as np

from medusa_onboard.links.sim_ports import sim_ports
from medusa_onboard.roles.follower import ESTIMATE_COLUMNS
from sitl.mission import LoadedMission
from sitl.physics.channel import OutlierLeg
from sitl.results.outputs import write_mission
from sitl.results.scoring import (
    RANGE_COLUMNS,
    RunResult,
    fill_true_ranges,
    mark_outliers,
    score,
)
from sitl.world import VEHICLES

VEHICLE_CONFIGS = ("follower.toml", "leader2.toml", "leader3.toml")  # sysids 1, 2, 3
EXIT_LINK = 4


def check_port_base(port_base: int) -> None:
    """Raise ValueError unless ``port_base`` gives a valid port block for the world and every
    vehicle: ``HilConfig.base_port``'s bounds (what the daemons accept), every port of
    :func:`~medusa_onboard.links.sim_ports.sim_ports` in 1..65535."""
    from pydantic import ValidationError

    from medusa_onboard.links.vehicle.hil import HilConfig

    try:
        HilConfig(base_port=port_base)
    except ValidationError as e:
        raise ValueError(e.errors()[0]["msg"]) from None
    for i in VEHICLES:
        sim_ports(port_base, i)


def check_gcs_port(gcs_port: int, port_base: int) -> None:
    """Raise ValueError if ``gcs_port`` is one of the ports the run with ``port_base`` binds
    (the telemetry would land in a HIL or radio socket)."""
    bound: set[int] = set()
    for i in VEHICLES:
        p = sim_ports(port_base, i)
        bound |= {p.hil_world, p.hil_vehicle, p.acoustic_world, p.radio_relay, p.radio,
                  p.gcs_local}
    if gcs_port in bound:
        raise ValueError(f"is one of the run's own ports ({min(bound)}..{max(bound)}, "
                         f"from --port-base {port_base})")


def vehicle_configs(vehicles_dir: Path) -> list[Path]:
    """The three vehicle config files in ``vehicles_dir``; ValueError naming a missing one."""
    paths = [vehicles_dir / cfg for cfg in VEHICLE_CONFIGS]
    for p in paths:
        if not p.is_file():
            raise ValueError(f"{p}: vehicle config not found")
    return paths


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
    world = json.loads((out / "world.json").read_text())
    legs = world.get("outlier_legs")
    mark_outliers(ranges, None if legs is None else [OutlierLeg(**leg) for leg in legs],
                  lm.follower.ranging.reply_timeout)
    headings = [(r["t"], int(r["leader"]), r["heading"]) for r in ranges]
    res = RunResult(truth=truth, estimates=est, ranges=ranges, headings=headings)
    res.metrics = score(
        res, lm, wall,
        ranges_requested=world["pings_sent"],
        ranges_timeout=max(0, world["pings_sent"] - len(ranges)),
        late_transmissions=world["late_transmissions"],
        radio_sent=world["radio_sent"],
        radio_lost=world["radio_lost"],
    )
    return res


def run_mission(lm: LoadedMission, out: Path, port_base: int, speed: float,
                vehicles_dir: Path, gcs_port: int,
                progress: Callable[[float], None] | None = None) -> RunResult:
    """Start the world and the daemons, wait for the end, stop everything, score.

    ``speed``: 0 = lockstep, else X times real time. ``gcs_port``: the daemons' GCS
    telemetry target on 127.0.0.1. ``progress`` is called with the simulated time [s] the
    world reports (every 10 s and at the end).
    """
    mission = write_mission(lm, out)  # what every process runs: the folder keeps it
    logs = out / "logs"
    if logs.exists():  # the daemons append to their logs: start this run's from empty
        shutil.rmtree(logs)
    logs.mkdir()
    py = sys.executable
    children: list[Child] = []
    wall0 = time.perf_counter()
    try:
        world = Child("world", [py, "-m", "sitl.multiprocess.world_process", str(mission),
                                "--out", str(out), "--port-base", str(port_base),
                                "--speed", str(speed)],
                      logs / "world.log", stdout_pipe=True)
        children.append(world)
        line = world.proc.stdout.readline().decode().strip()
        if line != "ready":
            raise RuntimeError(f"the world did not start (see {logs / 'world.log'})")
        for cfg in vehicle_configs(vehicles_dir):
            children.append(Child(cfg.stem, [
                py, "-m", "medusa_onboard.daemon", "--config", str(cfg),
                "--profile", "sim", "--mission", str(mission), "--port-base", str(port_base),
                "--gcs-port", str(gcs_port), "--log-dir", str(logs)],
                logs / f"{cfg.stem}.stderr.log"))
        failed: list[str] = []
        watcher = threading.Thread(target=_watch, args=(world, children[1:], failed), daemon=True)
        watcher.start()
        for raw in world.proc.stdout:
            parts = raw.decode().split()
            if progress is not None and len(parts) == 2 and parts[0] in ("t", "done"):
                progress(float(parts[1]))
        code = world.proc.wait()
        if failed:
            raise RuntimeError(f"{failed[0]} (see its log in {logs})")
        if code != 0:
            raise RuntimeError(f"the world exited with code {code} (see {logs / 'world.log'})")
    finally:
        for c in reversed(children):  # daemons first: they zero thrust and flush their logs
            c.stop()
    return collect(lm, out, time.perf_counter() - wall0)
