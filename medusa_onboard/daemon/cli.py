"""``medusa-onboard``: the command line of the onboard daemon (one process per vehicle).

    medusa-onboard --config configs/vehicles/NAME.toml [--profile sim|hardware]
                   [--mission M.toml] [--port-base B] [--gcs-port PORT] [--log-dir DIR]
                   [--link-timeout S] [--keys DIR] [--parent-pid PID]

Flags are checked before anything is read, opened or created, and each error names its
flag (``medusa-onboard: error: --FLAG: ...``, exit 2):

- ``--config``, ``--mission``: readable files;
- ``--port-base B``: the run's whole port block B .. B + 39 inside the range
  ``HilConfig.base_port`` accepts (1024..65000);
- ``--gcs-port PORT``: the UDP port (1..65535) of the GCS telemetry target for this run;
  default the config's ``gcs.port`` (14550), or B + 4 with ``gcs.follow_port_base``;
- ``--log-dir``: a writable folder, or creatable in one (tried with a temporary file,
  removed at once);
- ``--link-timeout S``: replaces the config's ``link_timeout`` [s, wall] for this run,
  within the bounds of that key (the SITL orchestrator passes one longer than the world's
  own timeouts, so the world names a silent process before a daemon gives up);
- ``--keys DIR``: a folder of signing keys (``medusa-monitor keygen --out DIR``) replacing
  the config's ``[security]`` key files by ``DIR/vehicle-<sysid>.key`` and, for a leader,
  ``DIR/fleet.key`` (a missing or bad one: configuration error naming it);
- ``--parent-pid PID``: stop (exit 0, as on SIGTERM) within ``flush_period`` once the
  daemon's parent is no longer process PID (the SITL orchestrator passes its own pid, so
  a killed orchestrator leaves no daemon behind, also where ``PR_SET_PDEATHSIG`` is not
  available); must be the daemon's parent at start.

Then the vehicle config, the mission's plan and the role core are validated
(:mod:`medusa_onboard.daemon.role_core`): a bad value is reported as
``medusa-onboard: configuration error: FILE: KEY: REASON`` (exit 2) before the logs or any
link are opened. Only then are the logs opened and the daemon run
(:mod:`medusa_onboard.daemon.app`).

This module imports only the standard library at load time, so ``--help`` and a bad flag
answer without importing pydantic, numpy or any link (a port flag imports the config
models for its bounds); the rest is imported when needed.

Exit codes:

==  ======================================================================================
0   stopped by SIGINT or SIGTERM, or its ``--parent-pid`` is gone (thrust zeroed, logs
    flushed); ``--help``
1   internal error (10 failed control frames in a row; see NAME.log)
2   bad arguments or configuration (vehicle config, mission): the message names the flag,
    or the file, the key and the reason; no arguments at all: the usage
3   a link could not be opened at start (a port in use: the port and its holder named)
4   link lost: in SITL no sensor frame from the world for ``link_timeout`` s of wall time
    (``start_timeout`` before the first one; until then a line every 5 s says what it
    waits for); thrust is zeroed first
5   a log file could not be opened in ``--log-dir`` (disk full, read-only): named
==  ======================================================================================
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from medusa_onboard.daemon.exit_codes import (  # noqa: F401  (re-exported: the table above)
    EXIT_CONFIG,
    EXIT_DISK,
    EXIT_INTERNAL,
    EXIT_LINK_LOST,
    EXIT_LINK_START,
    EXIT_OK,
)
from medusa_onboard.daemon.profiles import HARDWARE, PROFILES, SIM

if TYPE_CHECKING:
    from medusa_onboard.daemon.role_core import RunSetup

PROG = "medusa-onboard"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG,
                                description="MEDUSA onboard daemon (one process per vehicle)")
    p.add_argument("--config", required=True, help="vehicle config (configs/vehicles/NAME.toml)")
    p.add_argument("--profile", choices=PROFILES, default=SIM,
                   help=f"link implementations: {SIM} (SITL) or {HARDWARE} (default {SIM})")
    p.add_argument("--mission", default=None,
                   help="mission TOML (default: the vehicle config's, relative to that file)")
    p.add_argument("--port-base", type=int, default=None, metavar="B",
                   help="sim: base UDP port B of the run, which uses B .. B+39 "
                   "(default: profile.sim.vehicle.base_port)")
    p.add_argument("--gcs-port", type=int, default=None, metavar="PORT",
                   help="UDP port of the GCS telemetry target for this run (default: the "
                   "config's gcs.port, 14550; B+4 with gcs.follow_port_base)")
    p.add_argument("--log-dir", default="logs", help="log folder (default logs/)")
    p.add_argument("--link-timeout", type=float, default=None, metavar="S",
                   help="sim: no sensor frame for S wall seconds = the world is gone, exit 4 "
                   "(default: the config's link_timeout)")
    p.add_argument("--keys", default=None, metavar="DIR",
                   help="signing keys: DIR/vehicle-<sysid>.key (commands) and DIR/fleet.key "
                   "(leaders' radio) instead of the config's [security] files")
    p.add_argument("--parent-pid", type=int, default=None, metavar="PID",
                   help="stop (exit 0) once the parent process PID is gone (the SITL "
                   "orchestrator passes its own)")
    return p


# ---------------------------------------------------------------------- flag checks
def _file_problem(flag: str, name: str) -> str | None:
    path = Path(name)
    if not path.exists():
        return f"{flag}: {name}: no such file"
    if not path.is_file():
        return f"{flag}: {name}: not a file"
    if not os.access(path, os.R_OK):
        return f"{flag}: {name}: not readable"
    return None


def _log_dir_problem(name: str) -> str | None:
    """Why ``--log-dir`` cannot hold the logs. Creates nothing that stays: the write test
    is a temporary file in the folder (or in its deepest existing parent), removed at once."""
    import tempfile  # not for --help

    path = Path(name)
    if path.exists() and not path.is_dir():
        return f"--log-dir: {name}: exists and is not a folder"
    where = path.absolute()
    while not where.exists():
        where = where.parent
    if not where.is_dir():
        return f"--log-dir: {name}: cannot be created, {where} is not a folder"
    try:
        with tempfile.TemporaryFile(dir=where):
            pass
    except OSError as e:
        if where == path.absolute():
            return f"--log-dir: {name}: folder not writable: {e.strerror}"
        return f"--log-dir: {name}: cannot be created in {where}: {e.strerror}"
    return None


def _range_problem(flag: str, value: int, lo: int, hi: int, what: str) -> str | None:
    if lo <= value <= hi:
        return None
    return f"{flag}: must be {lo}..{hi} ({what}), got {value}"


def _dialect_first() -> None:
    """Import the MAVLink dialect before the other big modules. Where no bytecode is
    cached (``PYTHONDONTWRITEBYTECODE``), compiling its 1.8 MB of source takes some 65 MB of
    syntax tree, freed before numpy, scipy and pydantic load into that memory: the peak
    RSS is about 30 MB lower than with the dialect last. With bytecode it is 10 MB."""
    import medusa_onboard.dialect.medusa  # noqa: F401


def check_args(args: argparse.Namespace) -> str | None:
    """The first problem with the flags, naming the flag, or None. Reads and creates
    nothing (the port ranges come from the config models, imported only when a port flag
    is given)."""
    problem = _file_problem("--config", args.config)
    if problem is None and args.parent_pid is not None and args.parent_pid != os.getppid():
        problem = f"--parent-pid: {args.parent_pid} is not this process's parent"
    if problem is None and args.keys is not None and not Path(args.keys).is_dir():
        problem = f"--keys: {args.keys}: not a folder"
    if problem is None and args.mission is not None:
        problem = _file_problem("--mission", args.mission)
    models = (args.link_timeout, args.port_base, args.gcs_port) != (None, None, None)
    if problem is None and models:
        _dialect_first()  # before the config models import numpy and pydantic
    if problem is None and args.link_timeout is not None:
        from medusa_onboard.daemon.vehicle_config import link_timeout_range

        lo, hi = link_timeout_range()
        if not lo < args.link_timeout <= hi:  # also refuses nan
            problem = f"--link-timeout: must be > {lo:g} and <= {hi:g} s, got {args.link_timeout}"
    if problem is None and (args.port_base is not None or args.gcs_port is not None):
        from medusa_onboard.daemon.vehicle_config import (
            RUN_PORTS,
            gcs_port_range,
            port_base_range,
        )

        if args.port_base is not None:
            problem = _range_problem("--port-base", args.port_base, *port_base_range(),
                                     f"the run uses ports B .. B+{RUN_PORTS - 1}")
        if problem is None and args.gcs_port is not None:
            problem = _range_problem("--gcs-port", args.gcs_port, *gcs_port_range(),
                                     "a UDP port")
    return problem or _log_dir_problem(args.log_dir)


def parse_args(argv: list[str] | None) -> argparse.Namespace | int:
    """The checked flags, or the exit code when there is nothing to run (``--help``: 0, a
    bad flag: 2, after argparse's usage message on stderr)."""
    parser = build_parser()
    if not (sys.argv[1:] if argv is None else argv):  # alone: say how, do not wait
        parser.print_usage(sys.stderr)
        print(f"{PROG}: give at least --config (a vehicle config, configs/vehicles/NAME.toml)"
              f"; {PROG} --help for every flag", file=sys.stderr)
        return EXIT_CONFIG
    try:
        args = parser.parse_args(argv)
        problem = check_args(args)
        if problem is not None:
            parser.error(problem)
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else EXIT_CONFIG
    return args


# ---------------------------------------------------------------------- entry point
def main(argv: list[str] | None = None) -> int:
    """Console-script entry point; returns the exit code (see the module docstring)."""
    args = parse_args(argv)
    if isinstance(args, int):
        return args
    _dialect_first()
    from medusa_onboard.common.config import ConfigError
    from medusa_onboard.daemon.lazy_filterpy import install as lazy_filterpy

    lazy_filterpy()  # before the role core builds its filters: no scipy.stats (-45 MB)
    try:
        from dataclasses import replace

        from medusa_onboard.daemon.role_core import load_run
        from medusa_onboard.daemon.vehicle_config import with_signing_state

        setup = load_run(args.config, args.profile, args.port_base, args.mission,
                         args.gcs_port, args.keys)
        setup = replace(setup, settings=with_signing_state(
            setup.settings, Path(args.log_dir), default_log_dir=args.log_dir == "logs"))
        if args.link_timeout is not None:
            from medusa_onboard.daemon.vehicle_config import with_link_timeout

            setup = replace(setup, settings=with_link_timeout(setup.settings, args.link_timeout))
    except ConfigError as e:
        print(f"{PROG}: configuration error: {e}", file=sys.stderr)
        return EXIT_CONFIG
    return run(setup, Path(args.log_dir), args.parent_pid)


def run(setup: RunSetup, log_dir: Path, parent_pid: int | None = None) -> int:
    """Open the logs in ``log_dir`` and run the daemon for ``setup`` (stopping once
    ``parent_pid`` is no longer the parent); returns the exit code."""
    import asyncio

    from medusa_onboard.daemon.app import Daemon
    from medusa_onboard.daemon.logs import RunLogs
    from medusa_onboard.daemon.role_core import ESTIMATE_COLUMNS, RANGE_COLUMNS
    from medusa_onboard.roles.log_names import TABLES, follower_table

    s = setup.settings
    follower = s.role == "follower"
    ids = setup.plan.follower_ids
    tables = {"tables": tuple(follower_table(k, s.sysid, ids) for k in TABLES)} if follower \
        else {}
    try:
        logs = RunLogs(log_dir, s.name, ESTIMATE_COLUMNS if follower else None,
                       RANGE_COLUMNS if follower else None, **tables)
    except OSError as e:
        print(f"{PROG}: cannot open the logs in {log_dir}: {e}", file=sys.stderr)
        return EXIT_DISK
    logs.attach()
    try:
        return asyncio.run(Daemon(setup, logs, parent_pid).main())
    finally:
        logs.close()


if __name__ == "__main__":
    sys.exit(main())
