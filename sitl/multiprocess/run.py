"""Multi-process SITL: the world and a ``medusa-onboard`` daemon per vehicle as real
subprocesses.

``medusa-sitl run MISSION.toml --out DIR [--seed N] [--realtime | --speed X]
[--port-base B] [--gcs-port P]`` writes the resolved mission into ``DIR/mission.toml``
(``sitl.results.outputs.write_mission``), starts ``python -m sitl.multiprocess.world_process``
on it and, once the world is listening, one daemon per vehicle of the mission's plan
(its followers and its two leaders; configs from ``--vehicles DIR``, the shipped
``configs/vehicles/{follower,leader2,leader3}.toml`` for the paper's three, others
generated from the role's template: :mod:`sitl.multiprocess.vehicles`; profile ``sim``,
the run's mission for the plan, GCS telemetry to ``127.0.0.1:P``, ``--link-timeout``
longer than the world's and the watchdog's bounds: :func:`sitl.mission.daemon_link_timeout`,
and ``--keys DIR/keys``: fresh signing keys written for each run by :func:`write_run_keys`,
so the leaders' radio is signed end to end through the world's relay, which forwards the
frames unchanged).
With ``[sitl] modem = "evologics"`` one emulated S2C modem per vehicle
(``python -m sitl.emulator.lockstep``) is started between the world and the daemons, and
each daemon's sim profile drives it over TCP (``sim_ports(...).modem_tcp``).
Lockstep by default (as fast as the processes answer); ``--realtime`` / ``--speed X`` pace
the world by the wall clock.

The processes are watched by :class:`~sitl.multiprocess.supervisor.Supervisor`: the
mission's ``kill``, ``stall`` and ``world_freeze`` faults are injected at their simulated
time (the world drives the schedule), a daemon killed with an ``end`` is started again
then, an unplanned death ends the run (or is restarted, ``[sitl] restart_on_death``), a
silent world is named by the watchdog, SIGINT / SIGTERM end the run. Every child runs in
its own process group and is stopped whatever happens (daemons first, SIGTERM, SIGKILL
after a grace period): no orphans, no ports left bound.

The run folder gets each process's log, the daemons' ``.tlog`` files, the same
``metrics.json``, ``truth.csv``, ``estimates.csv``, ``ranges.csv``, ``modes.csv`` (the
daemons' ``NAME.modes.csv`` merged in time order) and figures as ``medusa-sitl simulate``
(a fleet: each follower scored on its slot, the tables with a ``follower`` column:
:mod:`sitl.multiprocess.collect`), and ``faults.json``
(:meth:`~sitl.multiprocess.supervisor.Outcome.as_dict`: what was injected and what
happened, with simulated and wall times, exit codes, the failure). A run that ended early
is still collected (:func:`~sitl.multiprocess.collect.collect` needs only what exists: the
world appends ``truth.csv`` as it goes) and scored where it lasted past the settle time.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from medusa_onboard.common.udp_ports import in_use_message, port_in_use
from medusa_onboard.links.run_token import RUN_TOKEN_ENV, TOKEN_LEN
from medusa_onboard.links.signing import fleet_key_path, vehicle_key_path, write_key_file
from medusa_onboard.links.sim_ports import run_block, sim_ports
from sitl.mission import LoadedMission, daemon_link_timeout
from sitl.multiprocess.collect import collect, merged_modes
from sitl.multiprocess.supervisor import DaemonSpec, Outcome, Supervisor
from sitl.multiprocess.vehicles import run_vehicles, write_configs
from sitl.results.outputs import (
    EXIT_OUTPUT,
    MODES_FILE,
    OutputError,
    write_mission,
    write_modes,
    write_text,
)
from sitl.results.scoring import RunResult

EXIT_PROCESS = 4
"""Exit code of ``medusa-sitl run`` when a process failed (named on stderr); a signal
gives 128 + its number (130 SIGINT, 143 SIGTERM)."""
FAULTS_FILE = "faults.json"
KEYS_DIR = "keys"
"""The run folder's signing keys (``fleet.key``, ``vehicle-N.key``), fresh for each run."""


def write_run_keys(folder: Path, ids: tuple[int, ...]) -> Path:
    """Fresh keys in ``folder`` (created, old keys replaced): ``fleet.key`` and
    ``vehicle-N.key`` for every vehicle of ``ids``. Returns ``folder`` (the daemons'
    ``--keys``)."""
    folder.mkdir(parents=True, exist_ok=True)
    write_key_file(fleet_key_path(folder), overwrite=True)
    for sysid in ids:
        write_key_file(vehicle_key_path(folder, sysid), overwrite=True)
    return folder


def check_port_base(port_base: int, ids: tuple[int, ...]) -> None:
    """Raise ValueError unless ``port_base`` gives a valid port block for the world and every
    vehicle of ``ids``: ``HilConfig.base_port``'s bounds (what the daemons accept), every
    port of :func:`~medusa_onboard.links.sim_ports.sim_ports` in 1..65535."""
    from pydantic import ValidationError

    from medusa_onboard.links.vehicle.hil import HilConfig

    try:
        HilConfig(base_port=port_base)
    except ValidationError as e:
        raise ValueError(e.errors()[0]["msg"]) from None
    for i in ids:
        sim_ports(port_base, i)


def run_ports(port_base: int, ids: tuple[int, ...]) -> set[int]:
    """Every UDP port of the block of ``port_base`` the world and the daemons of ``ids``
    may bind."""
    bound: set[int] = set()
    for i in ids:
        p = sim_ports(port_base, i)
        bound |= {p.hil_world, p.hil_vehicle, p.acoustic_world, p.radio_relay, p.radio,
                  p.gcs_local}
    return bound


def check_ports_free(port_base: int, ids: tuple[int, ...]) -> None:
    """Raise ValueError naming the first port of the run (:func:`run_ports`) that is already
    bound on 127.0.0.1, and the process holding it when /proc tells; before any child is
    started (otherwise the world would name it in its log only, seconds later)."""
    for port in sorted(run_ports(port_base, ids)):
        if port_in_use(port):
            raise ValueError(f"{in_use_message(port)}; choose another --port-base "
                             f"(the run uses {port_base}..{port_base + run_block(ids) - 1})")


def check_gcs_port(gcs_port: int, port_base: int, ids: tuple[int, ...]) -> None:
    """Raise ValueError if ``gcs_port`` is one of the ports the run with ``port_base`` binds
    (the telemetry would land in a HIL or radio socket)."""
    bound = run_ports(port_base, ids)
    if gcs_port in bound:
        raise ValueError(f"is one of the run's own ports ({min(bound)}..{max(bound)}, "
                         f"from --port-base {port_base})")


@dataclass
class RunReport:
    """What ``run_mission`` gives back: the collected, scored run and how it ended."""

    result: RunResult
    outcome: Outcome

    @property
    def exit_code(self) -> int | None:
        """None when the mission ran to its end (the criteria decide), else
        :data:`EXIT_PROCESS`, :data:`~sitl.results.outputs.EXIT_OUTPUT` (a process could
        not write its files) or 128 + the signal."""
        if self.outcome.signal is not None:
            return 128 + self.outcome.signal
        if self.outcome.failure is None:
            return None
        return EXIT_OUTPUT if self.outcome.disk else EXIT_PROCESS


def write_merged_modes(out: Path, names: list[str]) -> None:
    """``OUT/modes.csv`` from the daemons' ``NAME.modes.csv`` so far, replaced in one
    rename (a reader never sees half a file): the orchestrator calls it every second of
    the run, so the folder of a killed orchestrator still has it, at most 1 s behind. A
    write that fails (disk full) is skipped: the run goes on, and the write at its end
    names the file."""
    tmp = out / f".{MODES_FILE}.tmp"
    try:
        write_modes(tmp, merged_modes(out / "logs", names))
        os.replace(tmp, out / MODES_FILE)
    except (OutputError, OSError):
        tmp.unlink(missing_ok=True)


def daemon_argv(cfg: Path, mission: Path, port_base: int, gcs_port: int, logs: Path,
                link_timeout: float, keys: Path | None = None) -> list[str]:
    """The command of one vehicle's daemon in a run (the same at a restart)."""
    argv = [sys.executable, "-m", "medusa_onboard.daemon", "--config", str(cfg),
            "--profile", "sim", "--mission", str(mission), "--port-base", str(port_base),
            "--gcs-port", str(gcs_port), "--log-dir", str(logs),
            "--link-timeout", f"{link_timeout:g}", "--parent-pid", str(os.getpid())]
    return argv if keys is None else [*argv, "--keys", str(keys)]


def emulator_argv(mission: Path, port_base: int, sysid: int) -> list[str]:
    """The command of vehicle ``sysid``'s emulated S2C modem in a run (``[sitl] modem =
    "evologics"``): the world's acoustic link and its AT port from ``sim_ports``."""
    p = sim_ports(port_base, sysid)
    return [sys.executable, "-m", "sitl.emulator.lockstep", str(mission), "--sysid",
            str(sysid), "--world-port", str(p.acoustic_world), "--tcp-port", str(p.modem_tcp)]


def run_mission(lm: LoadedMission, out: Path, port_base: int, speed: float,
                vehicles_dir: Path, gcs_port: int,
                progress: Callable[[float], None] | None = None,
                keys: Path | None = None) -> RunReport:
    """Start the world and the daemons (one per vehicle of the plan, configs from
    ``vehicles_dir``: :func:`~sitl.multiprocess.vehicles.run_vehicles`), watch them to the
    end, stop everything, collect and score what was written (also after a failure or a
    signal), write ``faults.json``.

    ``speed``: 0 = lockstep, else X times real time. ``gcs_port``: the daemons' GCS
    telemetry target on 127.0.0.1. ``progress`` is called with the simulated time [s] the
    world reports (every 10 s and at the end). ``keys``: the run's signing keys when the
    caller wrote them already (:func:`write_run_keys`: ``medusa-sitl run --monitor`` gives
    them to the monitor first), else fresh ones in ``OUT/keys``.
    """
    mission = write_mission(lm, out)  # what every process runs: the folder keeps it
    logs = out / "logs"
    try:
        if logs.exists():  # the daemons append to their logs: start this run's from empty
            shutil.rmtree(logs)
        logs.mkdir()
        for stale in ("truth.csv", "world.json", FAULTS_FILE, MODES_FILE, "metrics.json"):
            (out / stale).unlink(missing_ok=True)
        vehicles = run_vehicles(lm, vehicles_dir)
        keys = keys or write_run_keys(out / KEYS_DIR, tuple(v.sysid for v in vehicles))
    except OSError as e:
        raise OutputError(e.filename or out, e.strerror or str(e)) from None
    write_configs(vehicles, out)
    names = [v.name for v in vehicles]
    link_timeout = daemon_link_timeout(lm.mission.sitl)
    # the world and every daemon (restarts too) inherit it: the acoustic relay and the HIL
    # links take only them (medusa_onboard.links.run_token)
    os.environ[RUN_TOKEN_ENV] = secrets.token_hex(TOKEN_LEN)
    specs = [DaemonSpec(v.name, v.sysid, daemon_argv(v.config(out), mission, port_base,
                                                     gcs_port, logs, link_timeout, keys),
                        logs / f"{v.name}.stderr.log") for v in vehicles]
    world_argv = [sys.executable, "-m", "sitl.multiprocess.world_process", str(mission),
                  "--out", str(out), "--port-base", str(port_base), "--speed", str(speed)]
    modems = [DaemonSpec(f"{v.name} modem", v.sysid, emulator_argv(mission, port_base, v.sysid),
                         logs / f"{v.name}.modem.log")
              for v in vehicles] if lm.mission.sitl.modem == "evologics" else []
    wall0 = time.perf_counter()
    outcome = Supervisor(world_argv, logs / "world.log", specs, lm.mission.sitl,
                         progress, tick=lambda: write_merged_modes(out, names),
                         modems=modems, batch=speed == 0).run()
    res = collect(lm, out, time.perf_counter() - wall0, names)
    try:
        write_text(out / FAULTS_FILE, json.dumps(outcome.as_dict(), indent=2, default=str)
                   + "\n")
    except OutputError:
        if not outcome.disk:  # else the failure already names the first file not written
            raise
    return RunReport(res, outcome)
