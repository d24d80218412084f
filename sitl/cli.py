"""``medusa-sitl``: run missions in simulation.

    medusa-sitl simulate MISSION.toml --out DIR [--seed N] [--no-figures] [--quiet]
    medusa-sitl run MISSION.toml --out DIR [--seed N] [--realtime | --speed X] [--port-base B]
        [--gcs-port P] [--vehicles DIR] [--monitor | --web [--web-port P]] [--no-figures]
        [--quiet]
    medusa-sitl sweep MISSION.toml [MISSION.toml ...] --seeds N [--set KEY=V1,V2,...]...
        --out DIR [--workers K | --scheduler tcp://HOST:PORT] [--figures] [--quiet]
    medusa-sitl emulate MISSION.toml --at N,E,D --at N,E,D [...] [--port 9200]
        [--host-latency-ms X] [--seed S] [--data-mode] [--pty-dir DIR] [--duration S]

Exit codes: 0 the mission's pass criteria hold (``sweep``: in every run), 1 they fail
(``sweep``: a run failed them or could not run; the others are done and recorded), 2 bad
configuration or flags (checked before any work or run: the message names the flag or the
file); ``run`` also: 4 a process of the run failed (stalled, froze, died, did not start;
named on stderr, what was collected is written), 130 / 143 stopped by SIGINT / SIGTERM
(every child stopped, what was collected written); 5 a file of the output folder could not
be written (disk full, read-only): one line naming the process and the file.

Only the standard library is imported until the flags are checked, so ``--help`` and flag
errors answer at once; the simulator (numpy, pydantic, the dialect, filterpy and scipy,
matplotlib for the figures) is imported by the command that needs it.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING

from medusa_onboard.monitor.cli import DEFAULT_WEB_PORT
from sitl.run_frontends import front_ends

if TYPE_CHECKING:
    from sitl.campaign.grid import Param
    from sitl.mission import LoadedMission
    from sitl.results.scoring import RunResult

EXIT_PASS, EXIT_FAIL, EXIT_CONFIG = 0, 1, 2
DEFAULT_PORT_BASE = 14600
DEFAULT_GCS_PORT = 14550  # QGroundControl's and medusa-monitor's port


class FlagError(Exception):
    """A flag or file given on the command line that cannot work (exit 2, before any work)."""


# ------------------------------------------------------------------ flag types (argparse)
def _seed(text: str) -> int:
    try:
        seed = int(text)
    except ValueError:
        seed = -1
    if seed < 0:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0, got {text!r}")
    return seed


def _speed(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = math.nan
    if not (math.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(
            f"must be a number > 0 (times real time; omit it for lockstep), got {text!r}")
    return x


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        port = 0
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"must be a UDP port 1..65535, got {text!r}")
    return port


def _count(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}")
    return n


def _set(text: str) -> Param:
    from sitl.campaign.grid import parse_set  # standard library only

    try:
        return parse_set(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _scheduler(text: str) -> str:
    from urllib.parse import urlsplit

    try:
        u = urlsplit(text)
        ok = u.scheme in ("tcp", "tls") and bool(u.hostname) and u.port is not None
    except ValueError:  # a port out of range
        ok = False
    if not ok or u.path or u.query or u.fragment:
        raise argparse.ArgumentTypeError(
            f"must be a Dask scheduler address tcp://HOST:PORT (or tls://), got {text!r}")
    return text


# ------------------------------------------------------------------ path checks
def check_mission_file(path: str) -> Path:
    """The mission file, which must exist and be a file."""
    p = Path(path)
    if not p.exists():
        raise FlagError(f"{p}: mission file not found")
    if not p.is_file():
        raise FlagError(f"{p}: not a mission file (a folder?)")
    return p


def check_out(path: str) -> Path:
    """``--out``: a folder we can write in, or one we can create. Nothing is created here
    (a configuration error found later must leave no folder behind)."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise FlagError(f"--out {out}: exists and is not a folder")
    here = out
    while not here.exists():  # the nearest existing ancestor is where writing starts
        here = here.parent
    if not here.is_dir():
        raise FlagError(f"--out {out}: {here} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=here):  # the real test: root ignores mode bits
            pass
    except OSError as e:
        raise FlagError(f"--out {out}: cannot write in {here} ({e.strerror})") from None
    return out


# ------------------------------------------------------------------ shells
class Progress:
    """The progress bar of a run on stderr, in simulated seconds (tqdm)."""

    def __init__(self, duration: float, desc: str, enabled: bool) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=duration, unit="sim s", disable=not enabled, file=sys.stderr,
                        desc=desc, bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} sim s "
                        "[{elapsed}<{remaining}]")

    def __call__(self, t: float) -> None:
        """The run has reached simulated time ``t`` [s]."""
        self.bar.update(t - self.bar.n)

    def finish(self, t_end: float) -> None:
        """The mission ended at ``t_end`` [s]: 100 %, also when it ended before its duration
        (the leaders reached the end of the path)."""
        self.bar.total = t_end
        self(t_end)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.bar.close()


def _load(args: argparse.Namespace) -> LoadedMission:
    from sitl.mission import load_mission

    return load_mission(args.mission, seed=args.seed)


def _simulate(args: argparse.Namespace) -> int:
    lm = _load(args)
    from sitl.simulate import Simulation

    m = lm.mission
    sim = Simulation(lm)
    with Progress(m.duration, f"{m.name} seed {m.seed}", not args.quiet) as bar:
        res = sim.run(bar)
        bar.finish(res.metrics["sim_seconds"])
    return _finish(res, lm, args)


def _run(args: argparse.Namespace) -> int:
    from sitl.multiprocess.run import (
        check_gcs_port,
        check_port_base,
        check_ports_free,
        run_mission,
        write_run_keys,
    )
    from sitl.multiprocess.vehicles import run_vehicles, truth_columns, vehicle_ids

    lm = _load(args)  # the plan's vehicle ids size the port block
    truth_columns(lm)  # the world carries these vehicles (ConfigError, before any process)
    ids = vehicle_ids(lm)
    try:
        check_port_base(args.port_base, ids)
    except ValueError as e:
        raise FlagError(f"--port-base {args.port_base}: {e}") from None
    try:
        check_gcs_port(args.gcs_port, args.port_base, ids)
    except ValueError as e:
        raise FlagError(f"--gcs-port {args.gcs_port}: {e}") from None
    try:
        check_ports_free(args.port_base, ids)
    except ValueError as e:
        raise FlagError(f"--port-base {args.port_base}: {e}") from None
    beside = Path(args.mission).parent.parent / "vehicles"
    vehicles = Path(args.vehicles or (beside if beside.is_dir() else "configs/vehicles"))
    try:
        run_vehicles(lm, vehicles)
    except ValueError as e:
        raise FlagError(f"--vehicles: {e}") from None
    speed = 1.0 if args.realtime else (args.speed or 0.0)
    m = lm.mission
    gcs = args.monitor or args.web
    keys = write_run_keys(Path(args.out) / "keys", ids) if gcs else None  # for both
    with front_ends(Path(args.out), Path(args.mission), args.gcs_port, args.monitor,
                    args.web_port if args.web else None) as fe, \
            Progress(m.duration, f"{m.name} seed {m.seed} (SITL)",
                     not (args.quiet or fe.monitor)) as bar:
        report = run_mission(lm, Path(args.out), args.port_base, speed, vehicles,
                             args.gcs_port, progress=bar, keys=keys)
        if report.exit_code is None:
            bar.finish(report.result.metrics["sim_seconds"])
    if report.exit_code is None:
        return _finish(report.result, lm, args)
    return _failed_run(report.result, lm, args, report.outcome.failure or "", report.exit_code)


def _failed_run(res: RunResult, lm: LoadedMission, args: argparse.Namespace, failure: str,
                code: int) -> int:
    """A run a process failure or a signal ended: name it, write what was collected (no
    figures), return ``code``."""
    from sitl.results.metrics import record_verdict
    from sitl.results.outputs import EXIT_OUTPUT, OutputError, write_run

    print(f"medusa-sitl: {failure}", file=sys.stderr)
    mt = res.metrics
    if "eps_rms" in mt:
        record_verdict(mt, lm.mission)
    mt.update(passed=False, failure=failure, seed=lm.mission.seed, mission=lm.mission.name)
    try:
        write_run(res, lm, Path(args.out), figures=False)
    except OutputError:
        if code != EXIT_OUTPUT:  # else the line above already named the first file
            raise
    print(f"stopped at t = {mt['sim_seconds']:.1f} s; what was collected is in {args.out} "
          "(faults.json: what happened)")
    return code


def _sweep(args: argparse.Namespace) -> int:
    import os

    from sitl.campaign.grid import GridError, check_sets, mission_files, seeds_text

    try:
        check_sets(args.sets)
        n_missions = len(mission_files(args.missions))
    except GridError as e:
        raise FlagError(str(e)) from None
    from sitl.campaign.engines import DaskCluster, EngineError, InProcess, LocalPool
    from sitl.campaign.report import RUNS_CSV, STATUS_ERROR, STATUS_FAILED, STATUS_PASSED
    from sitl.campaign.report import SUMMARY_MD as SUMMARY
    from sitl.campaign.sweep import RUNS_DIR, SweepSpec, run_sweep

    workers = args.workers or os.cpu_count() or 1
    engine = (DaskCluster(args.scheduler) if args.scheduler
              else InProcess() if workers == 1 else LocalPool(workers))
    missions = tuple(map(Path, args.missions))
    spec = SweepSpec(missions[0] if n_missions == 1 else missions, tuple(args.sets),
                     args.seeds, args.figures)
    try:
        res = run_sweep(spec, Path(args.out), engine, progress=not args.quiet)
    except (GridError, EngineError) as e:
        raise FlagError(str(e)) from None
    n = len(res.records)
    sets = n // args.seeds // n_missions
    grid = f"{n_missions} missions x {sets}" if n_missions > 1 else f"{sets}"
    print(f"sweep of {res.title}: {n} runs ({grid} parameter sets x seeds "
          f"{seeds_text(args.seeds)}), {res.ran} run on {res.engine}, {res.reused} taken from "
          f"an earlier invocation: {res.count(STATUS_PASSED)} passed, "
          f"{res.count(STATUS_FAILED)} failed their criteria, {res.count(STATUS_ERROR)} could "
          f"not run; {res.wall_seconds:.0f} s -> {'PASS' if res.all_passed else 'FAIL'}")
    for r in res.records:
        if r.status == STATUS_ERROR:
            print(f"  error: {r.point.run_id}: {r.error}")
        elif r.status == STATUS_FAILED:
            print(f"  failed: {r.point.run_id}: {'; '.join(r.metrics['failed_criteria'])}")
    out = Path(args.out)
    print(f"outputs in {out}: {out / RUNS_CSV}, {out / SUMMARY}, {len(res.plots)} plots, "
          f"{out / RUNS_DIR}/<run id>/ (each with the mission.toml that repeats it)")
    return EXIT_PASS if res.all_passed else EXIT_FAIL


def _finish(res: RunResult, lm: LoadedMission, args: argparse.Namespace) -> int:
    """Pass criteria, outputs and the one-line summary, the same for both shells."""
    from sitl.results.metrics import record_verdict
    from sitl.results.outputs import MISSION_FILE, write_run

    m = lm.mission
    failed = record_verdict(res.metrics, m)
    write_run(res, lm, Path(args.out), figures=not args.no_figures)
    mt = res.metrics
    print(
        f"{m.name} seed {m.seed}: eps_rms {mt['eps_rms']:.3f} m, eps_max {mt['eps_max']:.3f} m, "
        f"delta_p95 {mt['delta_p95']:.3f} m, delta_max {mt['delta_max']:.3f} m, "
        f"ranges {mt['ranges_ok']}/{mt['ranges_requested']}, "
        f"{mt['real_time_factor']:.0f}x real time -> {'PASS' if not failed else 'FAIL'}"
    )
    if "followers" in mt:  # a fleet: the top line is the first follower's
        sep = m.fleet.bounds.min_separation
        print(f"  fleet of {len(mt['followers'])}: worst eps_rms {mt['eps_rms_worst']:.3f} m, "
              f"delta_p95 {mt['delta_p95_worst']:.3f} m; closest approach "
              f"{mt['closest_approach_min']:.2f} m (min_separation {sep:g} m)")
    for f in failed:
        print(f"  failed: {f}")
    print(f"outputs in {args.out} (the resolved mission: {Path(args.out) / MISSION_FILE})")
    return EXIT_PASS if not failed else EXIT_FAIL


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="medusa-sitl", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)

    def common(s: argparse.ArgumentParser) -> None:
        s.add_argument("mission", help="mission TOML file (configs/missions/)")
        s.add_argument("--out", required=True,
                       help="output folder (created; gets mission.toml, the resolved mission "
                       "that reproduces the run)")
        s.add_argument("--seed", type=_seed, default=None,
                       help="override the mission's seed (whole number >= 0)")
        s.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
        s.add_argument("--quiet", action="store_true", help="no progress bar")

    s = sub.add_parser("simulate", help="deterministic in-process simulation of a mission")
    common(s)
    s.set_defaults(func=_simulate)
    r = sub.add_parser(
        "run", help="multi-process SITL: the world and an onboard daemon per vehicle",
        description="Multi-process SITL: the world and one medusa-onboard daemon per vehicle "
        "of the mission's plan, lockstep by default. Daemons: 'follower' (one follower) or "
        "'follower<id>' for each follower of [fleet], 'leader<id>' for each leader; each runs "
        "--vehicles DIR/NAME.toml when it has that sysid, else a config generated from the "
        "role's template into OUT/vehicles/NAME.toml. OUT gets mission.toml, metrics.json, "
        "truth.csv, estimates.csv, ranges.csv (a fleet: a 'follower' column, every "
        "follower's rows, scored on its slot as simulate does), modes.csv, figures, "
        "world.json, faults.json, keys/ and logs/ (each process's log, the daemons' .tlog, "
        "a follower's own estimates[_<id>].csv and ranges[_<id>].csv).")
    common(r)
    pace = r.add_mutually_exclusive_group()
    pace.add_argument("--realtime", action="store_true", help="pace to the wall clock")
    pace.add_argument("--speed", type=_speed, default=None,
                      help="pace to X (> 0) times real time (default: lockstep, as fast as "
                      "the processes answer)")
    r.add_argument("--port-base", type=_port, default=DEFAULT_PORT_BASE,
                   help="UDP ports B .. B + 10 (largest vehicle id + 1) - 1 derive from this "
                   "and the system ids (B + 39 for ids 1..3, B + 49 for fleet_tdma_k2's 1..4; "
                   "runs at the same time need bases that far apart; default "
                   f"{DEFAULT_PORT_BASE})")
    r.add_argument("--gcs-port", type=_port, default=DEFAULT_GCS_PORT,
                   help="UDP port on 127.0.0.1 the daemons send GCS telemetry to "
                   f"(default {DEFAULT_GCS_PORT})")
    r.add_argument("--vehicles", default=None,
                   help="folder of vehicle configs (default: ../vehicles beside the mission, "
                   "else configs/vehicles)")
    gcs = r.add_mutually_exclusive_group()
    gcs.add_argument("--monitor", action="store_true",
                     help="open medusa-monitor on the run in this terminal (no progress bar; "
                     "the run goes on when it is closed, its results print after)")
    gcs.add_argument("--web", action="store_true",
                     help="serve medusa-monitor web on the run at http://127.0.0.1:WEB_PORT/ "
                     "while it lasts (the run's keys: commands from the page)")
    r.add_argument("--web-port", type=_port, default=DEFAULT_WEB_PORT,
                   help=f"TCP port of --web's page (default {DEFAULT_WEB_PORT})")
    r.set_defaults(func=_run)
    w = sub.add_parser(
        "sweep", help="campaign of in-process runs: every mission file and combination of "
        "--set values, times seeds 1..N; resumable",
        description="Runs every combination of the --set values (in flag order) times seeds "
        "1..N, for each mission file given (two or more: the mission is one more swept key, "
        "'mission', first in the grid, valued by the file's stem), skips runs already "
        "complete in --out, writes DIR/runs.csv, DIR/summary.md, "
        "DIR/plot_<metric>_vs_<key>.png and DIR/runs/<run id>/. Exit 0 every run passed its "
        "criteria, 1 some run failed them or could not run, 2 bad flags or configuration "
        "(before any run).")
    w.add_argument("missions", nargs="+", metavar="MISSION",
                   help="mission TOML file(s) (configs/missions/), given together; two or "
                   "more are swept as key 'mission' (each --set key must exist in each, and "
                   "no two may share a file stem)")
    w.add_argument("--seeds", type=_count, required=True,
                   help="run seeds 1..N of every parameter set (the file's own seed is not "
                   "used)")
    w.add_argument("--set", dest="sets", action="append", type=_set, default=[],
                   metavar="KEY=V1,V2,...",
                   help="sweep dotted mission key KEY (formation.d, channel.exchange_loss, "
                   "follower.core.heading_source, ...) over TOML scalar values; repeatable")
    w.add_argument("--out", required=True,
                   help="campaign folder (created; a second invocation resumes it)")
    where = w.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_count, default=None,
                       help="local worker processes (default: os.cpu_count(); 1 runs the "
                       "runs in this process)")
    where.add_argument("--scheduler", type=_scheduler, default=None,
                       help="run on the Dask cluster of the scheduler at tcp://HOST:PORT "
                       "(its workers need this project installed)")
    w.add_argument("--figures", action="store_true",
                   help="draw each run's figures (off by default)")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    w.set_defaults(func=_sweep)
    e = sub.add_parser(
        "emulate", help="emulated EvoLogics S2C modems on TCP (9200, 9201, ...) over the "
        "mission's acoustic channel, in real time: test a host against the AT protocol",
        description="Modem k (address k) at the k-th --at position serves AT commands "
        "on TCP 127.0.0.1:(port + k - 1); the modems share the mission's acoustic channel "
        "and have its [sitl.evologics] clocks; world time is the wall clock. Prints "
        "'ready PORT ...' when listening; stops on SIGINT / SIGTERM or after --duration.")
    e.add_argument("mission", help="mission TOML file: its [channel] and [sitl.evologics]")
    e.add_argument("--at", dest="positions", action="append", type=_position, default=[],
                   metavar="N,E[,D]", help="a modem's position [m, NED]; one per modem (2+)")
    e.add_argument("--port", type=_port, default=9200,
                   help="TCP port of modem 1 on 127.0.0.1; modem k on port + k - 1 "
                   "(default 9200, a real S2C's)")
    e.add_argument("--host-latency-ms", type=_nonnegative, default=0.0,
                   help="hold every line to a host a further U(0, X) ms (default 0)")
    e.add_argument("--seed", type=_seed, default=1, help="the channel's and latency's seed")
    e.add_argument("--data-mode", action="store_true",
                   help="power up in data mode (commands escaped with +++), as a real S2C")
    e.add_argument("--pty-dir", default=None,
                   help="also serve modem k on a pty linked at DIR/modem<k>")
    e.add_argument("--duration", type=_nonnegative, default=math.inf,
                   help="stop after this many seconds (default: at SIGINT / SIGTERM)")
    e.set_defaults(func=_emulate)
    return p


def _position(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        xyz = [float(p) for p in parts]
    except ValueError:
        xyz = []
    if len(xyz) not in (2, 3) or not all(math.isfinite(v) for v in xyz):
        raise argparse.ArgumentTypeError(f"a position is N,E[,D] in metres, got {text!r}")
    return (xyz[0], xyz[1], xyz[2] if len(xyz) == 3 else 0.0)


def _nonnegative(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = math.nan
    if not x >= 0:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text!r}")
    return x


def _emulate(args: argparse.Namespace) -> int:
    if len(args.positions) < 2:
        raise FlagError("emulate: give at least two modems (--at N,E[,D] each)")
    from sitl.emulator.realtime import serve
    from sitl.mission import load_mission

    lm = load_mission(args.mission)
    return serve(lm.mission, args.positions, args.port, args.host_latency_ms, args.seed,
                 args.data_mode, None if args.pty_dir is None else Path(args.pty_dir),
                 args.duration)


def _check_paths(args: argparse.Namespace) -> None:
    for mission in args.missions if args.command == "sweep" else [args.mission]:
        check_mission_file(mission)
    if args.command != "emulate":
        check_out(args.out)


def main(argv: list[str] | None = None) -> int:
    """The ``medusa-sitl`` command; returns the exit code (argparse's 2 on a bad flag)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:  # --help (0) or a flag argparse refused (2), already printed
        return int(e.code or 0) if not isinstance(e.code, str) else EXIT_CONFIG
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        _check_paths(args)
        return func(args)
    except FlagError as e:
        print(f"medusa-sitl: {e}", file=sys.stderr)
        return EXIT_CONFIG
    except KeyboardInterrupt:  # children were stopped on the way out
        print("medusa-sitl: interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        from medusa_onboard.common.config import ConfigError  # pydantic: not at start-up
        from sitl.results.outputs import EXIT_OUTPUT, OutputError

        if isinstance(e, OutputError):
            print(e, file=sys.stderr)
            return EXIT_OUTPUT
        if not isinstance(e, ConfigError):
            raise
        print(f"medusa-sitl: configuration error: {e}", file=sys.stderr)
        return EXIT_CONFIG


if __name__ == "__main__":
    sys.exit(main())
