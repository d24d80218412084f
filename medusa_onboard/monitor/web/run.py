"""``medusa-monitor web``: open the source, build the :class:`~.station.Station`, serve it.

Exit codes as the rest of ``medusa-monitor``: 0 stopped (Ctrl-C / SIGTERM), 1 a connection,
a file or the web address that cannot be opened, 2 a bad flag (argparse, and a
``--mission`` whose configuration is refused, named by file and key).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

EXIT_OK, EXIT_IO, EXIT_FLAG = 0, 1, 2
PROG = "medusa-monitor web"


def _say(text: str) -> None:
    print(f"{PROG}: {text}", file=sys.stderr, flush=True)


def mission_slots(path: Path) -> dict[int, tuple[float, float]]:
    """Each follower's slot (x, y) [m] in the formation frame from a mission's plan;
    ConfigError / OSError as :func:`~medusa_onboard.roles.plan.load_plan`."""
    from medusa_onboard.roles.plan import load_plan

    plan = load_plan(path)
    return {i: slot.position for i, slot in plan.slots.items()}


def run_web(args: argparse.Namespace) -> int:
    from medusa_onboard.common.config import ConfigError
    from medusa_onboard.monitor.commands import CommandSigner
    from medusa_onboard.monitor.fleet import Thresholds
    from medusa_onboard.monitor.sources import LiveSource
    from medusa_onboard.monitor.trust import TelemetryGate
    from medusa_onboard.monitor.web.replay import ReplayPlayer
    from medusa_onboard.monitor.web.server import serve
    from medusa_onboard.monitor.web.station import Station

    slots = None
    if args.mission is not None:
        try:
            slots = mission_slots(args.mission)
        except (ConfigError, OSError) as e:
            _say(f"--mission: {e}")
            return EXIT_FLAG
    tlog = None
    signer = None
    if args.replay is not None:
        try:
            source = ReplayPlayer(args.replay, args.speed)
        except (OSError, ValueError) as e:
            _say(f"--replay: {e}")
            return EXIT_IO
    else:
        tlog = None if args.no_tlog else (
            args.tlog or Path(time.strftime("medusa-monitor-%Y%m%d-%H%M%S.tlog")))
        try:
            source = LiveSource(args.connection, tlog, gate=TelemetryGate(args.keys))
        except (OSError, ValueError) as e:
            _say(f"{args.connection}: {e}")
            return EXIT_IO
        try:
            signer = CommandSigner(args.keys, link_id=args.link_id, state_dir=args.state_dir)
        except OSError as e:
            source.close()
            _say(f"--state-dir {args.state_dir}: {e}")
            return EXIT_IO
    station = Station(source, signer, thresholds=Thresholds(stale_after=args.stale_after),
                      slots=slots, tlog=None if tlog is None else str(tlog))
    try:
        serve(station, args.bind, args.port,
              lambda url: _say(f"{station.source.description} on {url} (Ctrl-C stops)"))
    except OSError as e:
        _say(f"--bind {args.bind} --port {args.port}: {e.strerror or e}")
        return EXIT_IO
    finally:
        if args.replay is None:
            source.close()
    if tlog is not None:
        _say(f"{source.frames_in} frames recorded to {tlog}")
    return EXIT_OK
