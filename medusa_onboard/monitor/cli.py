"""``medusa-monitor``: the ground station.

    medusa-monitor [CONNECTION] [--keys DIR] [--tlog FILE | --no-tlog] [--stale-after S]
    medusa-monitor replay FILE.tlog [--speed X]
    medusa-monitor web [CONNECTION] [--bind ADDR] [--port P] [--keys DIR] [--mission M.toml]
                   [--tlog FILE | --no-tlog]
    medusa-monitor web --replay FILE.tlog [--speed X]
    medusa-monitor plot FILE.tlog --out DIR
    medusa-monitor install-dialect [--check]
    medusa-monitor keygen --out DIR [--sysids 1,2,3 | --mission M.toml] [--overwrite]

CONNECTION is a pymavlink connection string (default ``udpin:0.0.0.0:14550``, where the
vehicles send their telemetry). ``--keys DIR`` holds the vehicles' command keys
(``vehicle-N.key``, written by ``keygen``); without it commands are unavailable. The live
dashboard records every frame received to ``--tlog`` (default
``medusa-monitor-YYYYmmdd-HHMMSS.tlog`` in the current folder). ``replay`` and the live
dashboard also take ``--screenshot FILE.svg --after S``: run headless (no terminal), save
the view after S s and quit (the README's picture). ``web`` serves the same ground station
as a page (:mod:`medusa_onboard.monitor.web`, docs/web-monitor.md) on ``--bind`` (default
127.0.0.1, loopback only) port ``--port`` (default 8080).

Exit codes: 0 done, 1 a connection or file that cannot be opened or read, 2 a bad flag
(checked before anything is opened, one line naming it): a connection string that is not
``udpin:HOST:PORT`` / ``udpout:`` / ``udp:`` / ``tcp:`` / ``tcpin:`` with a port 1..65535
or an existing serial device, ``--keys`` that is not an existing folder, ``--screenshot``
in a folder that cannot be written.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import NoReturn

DEFAULT_CONNECTION = "udpin:0.0.0.0:14550"
DEFAULT_WEB_PORT = 8080  # TCP port of medusa-monitor web's page
SUBCOMMANDS = ("web", "replay", "plot", "install-dialect", "keygen")
EXIT_OK, EXIT_IO, EXIT_FLAG = 0, 1, 2


def _link_id(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 0 <= v <= 255:
        raise argparse.ArgumentTypeError(f"a link id is 0..255, got {v}")
    return v


def _positive(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = math.nan
    if not (math.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text!r}")
    return x


class _Parser(argparse.ArgumentParser):
    """argparse with a bad flag as one line (``medusa-monitor: error: ...``, exit 2): no
    usage block (``--help`` has it)."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_FLAG, f"{self.prog}: error: {message} (--help: the usage)\n")


NET_SCHEMES = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")


def _connection(text: str) -> str:
    """A pymavlink connection string: ``SCHEME:HOST:PORT`` (a port 1..65535) or a serial
    device that exists (``/dev/ttyUSB0`` or ``/dev/ttyUSB0,57600``)."""
    scheme, _, rest = text.partition(":")
    if scheme in NET_SCHEMES:
        host, _, port = rest.rpartition(":")
        if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
            raise argparse.ArgumentTypeError(
                f"must be {scheme}:HOST:PORT with a port 1..65535, got {text!r}")
        return text
    device, _, baud = text.partition(",")
    if not Path(device).exists() or (baud and not baud.isdigit()):
        raise argparse.ArgumentTypeError(
            f"must be udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or a serial device "
            f"that exists (DEVICE[,BAUD]), got {text!r}")
    return text


def _keys_dir(text: str) -> Path:
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(
            f"{text}: no such folder (medusa-monitor keygen --out {text} writes one)")
    return path


def _screenshot(text: str) -> Path:
    """An SVG file to write: its folder must exist and be writable (tried at once)."""
    import tempfile

    path = Path(text)
    try:
        with tempfile.TemporaryFile(dir=path.parent.resolve()):
            pass
    except OSError as e:
        raise argparse.ArgumentTypeError(
            f"{text}: cannot write in {path.parent} ({e.strerror})") from None
    return path


def _sysids(text: str) -> list[int]:
    try:
        ids = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        ids = []
    if not ids or any(not 1 <= i <= 254 for i in ids):
        raise argparse.ArgumentTypeError(
            f"must be system ids 1..254 separated by commas, got {text!r}")
    return ids


def _screenshot_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--screenshot", type=_screenshot, default=None, metavar="FILE.svg",
                   help="save an SVG screenshot of the view after --after s, then quit")
    p.add_argument("--after", type=_positive, default=5.0, metavar="S",
                   help="seconds before the screenshot (default 5)")


def live_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="medusa-monitor", description="MEDUSA ground station: dashboard and commands "
        f"(subcommands: {', '.join(SUBCOMMANDS)}; medusa-monitor SUBCOMMAND --help)")
    p.add_argument("connection", nargs="?", default=DEFAULT_CONNECTION, type=_connection,
                   help=f"pymavlink connection string (default {DEFAULT_CONNECTION})")
    _live_flags(p)
    _screenshot_flags(p)
    return p


def _live_flags(p: argparse.ArgumentParser) -> None:
    """The flags of a live view (the dashboard and the web page)."""
    p.add_argument("--keys", type=_keys_dir, default=None, metavar="DIR",
                   help="folder of the vehicles' command keys (vehicle-N.key): commands "
                        "signed with them, telemetry verified with them")
    p.add_argument("--link-id", type=_link_id, default=None, metavar="N",
                   help="signing link id 0..255 of this monitor (default: random 1..255; "
                        "two monitors must not share one)")
    p.add_argument("--state-dir", type=Path, default=None, metavar="DIR",
                   help="keep the last signing timestamp per vehicle here (for a fixed "
                        "--link-id on a clock that may go back)")
    rec = p.add_mutually_exclusive_group()
    rec.add_argument("--tlog", type=Path, default=None, metavar="FILE",
                     help="record every frame received here (default: a timestamped "
                          "file in the current folder)")
    rec.add_argument("--no-tlog", action="store_true", help="record nothing")
    p.add_argument("--stale-after", type=_positive, default=5.0, metavar="S",
                   help="alert when a vehicle is not heard for S s (default 5)")


def _web_parser(p: argparse.ArgumentParser) -> None:
    p.description = ("the ground station in a browser: a page on http://BIND:PORT/ (live, or "
                     "a .tlog with a time slider)")
    p.add_argument("connection", nargs="?", default=DEFAULT_CONNECTION, type=_connection,
                   help=f"pymavlink connection string (default {DEFAULT_CONNECTION})")
    p.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                   help="address the page is served on (default 127.0.0.1: this machine "
                        "only; 0.0.0.0 for every interface)")
    p.add_argument("--port", type=_tcp_port, default=DEFAULT_WEB_PORT,
                   help=f"TCP port (default {DEFAULT_WEB_PORT})")
    p.add_argument("--mission", type=Path, default=None, metavar="M.toml",
                   help="draw this mission's slots (default: the paper's triangle on the "
                        "leaders' baseline)")
    p.add_argument("--replay", type=Path, default=None, metavar="FILE.tlog",
                   help="play this recorded run with a time slider instead of a connection")
    p.add_argument("--speed", type=_positive, default=1.0,
                   help="replay pace, times the recorded one (default 1)")
    _live_flags(p)


def _tcp_port(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 65535:
        raise argparse.ArgumentTypeError(f"must be a port 1..65535, got {text!r}")
    return int(text)


def sub_parser(name: str) -> argparse.ArgumentParser:
    p = _Parser(prog=f"medusa-monitor {name}")
    if name == "web":
        _web_parser(p)
    elif name == "replay":
        p.description = "play a recorded .tlog into the dashboard"
        p.add_argument("tlog", type=Path)
        p.add_argument("--speed", type=_positive, default=1.0,
                       help="times the recorded pace (default 1)")
        p.add_argument("--stale-after", type=_positive, default=5.0, metavar="S")
        _screenshot_flags(p)
    elif name == "plot":
        p.description = "the paper's figures from a .tlog"
        p.add_argument("tlog", type=Path)
        p.add_argument("--out", type=Path, required=True, metavar="DIR")
    elif name == "install-dialect":
        p.description = "install the medusa dialect where pymavlink's tools look (v1 and v2)"
        p.add_argument("--check", action="store_true",
                       help="exit 1 if it is missing or differs")
    elif name == "keygen":
        p.description = "write fresh signing keys: DIR/fleet.key and DIR/vehicle-N.key"
        p.add_argument("--out", type=Path, required=True, metavar="DIR")
        ids = p.add_mutually_exclusive_group()
        ids.add_argument("--sysids", type=_sysids, default=[1, 2, 3],
                         help="vehicles to make a key for (default 1,2,3)")
        ids.add_argument("--mission", type=Path, default=None, metavar="M.toml",
                         help="make a key for every vehicle of this mission's plan (its "
                         "fleet's followers and its leaders)")
        p.add_argument("--overwrite", action="store_true",
                       help="replace existing key files (the vehicles need the new ones)")
    return p


SCREENSHOT_SIZE = (170, 42)  # columns, lines of the headless terminal a screenshot is taken in


def _run_app(app, screenshot: Path | None, after: float) -> None:
    """Run ``app`` in this terminal; with ``screenshot``, headless (no terminal needed):
    the SVG is saved after ``after`` s and the app exits."""
    if screenshot is not None:
        def shoot() -> None:
            app.refresh_view()
            app.save_screenshot(filename=screenshot.name,
                                path=str(screenshot.parent.resolve()))
            app.exit()

        app.call_later(lambda: app.set_timer(after, shoot))
        app.run(headless=True, size=SCREENSHOT_SIZE)
        if not screenshot.is_file():
            raise OSError(f"--screenshot {screenshot}: not written")
        return
    app.run()


def _live(args: argparse.Namespace) -> int:
    from medusa_onboard.monitor.app import MonitorApp
    from medusa_onboard.monitor.commands import CommandSigner
    from medusa_onboard.monitor.fleet import FleetModel, Thresholds
    from medusa_onboard.monitor.sources import LiveSource
    from medusa_onboard.monitor.trust import TelemetryGate

    tlog = None if args.no_tlog else (
        args.tlog or Path(time.strftime("medusa-monitor-%Y%m%d-%H%M%S.tlog")))
    try:
        source = LiveSource(args.connection, tlog, gate=TelemetryGate(args.keys))
    except (OSError, ValueError) as e:  # in use, refused, a device that will not open
        print(f"medusa-monitor: {args.connection}: {e}", file=sys.stderr)
        return EXIT_IO
    model = FleetModel(Thresholds(stale_after=args.stale_after))
    try:
        signer = CommandSigner(args.keys, link_id=args.link_id, state_dir=args.state_dir)
    except OSError as e:
        source.close()
        print(f"medusa-monitor: --state-dir {args.state_dir}: {e}", file=sys.stderr)
        return EXIT_IO
    app = MonitorApp(source, model, signer, tlog)
    try:
        _run_app(app, args.screenshot, args.after)
    except OSError as e:
        print(f"medusa-monitor: {e}", file=sys.stderr)
        return EXIT_IO
    finally:
        source.close()
    if tlog is not None:
        print(f"medusa-monitor: {source.frames_in} frames recorded to {tlog}")
    return EXIT_OK


def _replay(args: argparse.Namespace) -> int:
    from medusa_onboard.monitor.app import MonitorApp
    from medusa_onboard.monitor.fleet import FleetModel, Thresholds
    from medusa_onboard.monitor.sources import ReplaySource

    try:
        source = ReplaySource(args.tlog, args.speed)
    except (OSError, ValueError) as e:
        print(f"medusa-monitor replay: {e}", file=sys.stderr)
        return EXIT_IO
    app = MonitorApp(source, FleetModel(Thresholds(stale_after=args.stale_after)))
    _run_app(app, args.screenshot, args.after)
    return EXIT_OK


def _plot(args: argparse.Namespace) -> int:
    from medusa_onboard.monitor.plot import write_figures

    try:
        files = write_figures(args.tlog, args.out)
    except (OSError, ValueError) as e:
        print(f"medusa-monitor plot: {e}", file=sys.stderr)
        return EXIT_IO
    for f in files:
        print(f)
    return EXIT_OK


def _keygen(args: argparse.Namespace) -> int:
    from medusa_onboard.links.signing import fleet_key_path, vehicle_key_path, write_key_file

    out: Path = args.out
    ids = args.sysids
    if args.mission is not None:
        from medusa_onboard.common.config import ConfigError
        from medusa_onboard.roles.plan import load_plan

        try:
            ids = load_plan(args.mission).vehicle_ids
        except (ConfigError, OSError) as e:
            print(f"medusa-monitor keygen: --mission: {e}", file=sys.stderr)
            return EXIT_FLAG
    paths = [fleet_key_path(out)] + [vehicle_key_path(out, i) for i in ids]
    existing = [p for p in paths if p.exists()]
    if existing and not args.overwrite:
        print(f"medusa-monitor keygen: {', '.join(map(str, existing))} exist(s); "
              "--overwrite to replace (the vehicles then need the new keys)", file=sys.stderr)
        return EXIT_FLAG
    try:
        out.mkdir(parents=True, exist_ok=True)
        out.chmod(0o700)
        for p in paths:
            write_key_file(p, overwrite=args.overwrite)
            print(p)
    except OSError as e:
        print(f"medusa-monitor keygen: {e}", file=sys.stderr)
        return EXIT_IO
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] in SUBCOMMANDS:
            name = argv.pop(0)
            args = sub_parser(name).parse_args(argv)
            if name == "install-dialect":
                from medusa_onboard.dialect import install

                return install.main(["--check"] if args.check else [])
            if name == "web":
                from medusa_onboard.monitor.web.run import run_web

                return run_web(args)
            return {"replay": _replay, "plot": _plot, "keygen": _keygen}[name](args)
        return _live(live_parser().parse_args(argv))
    except SystemExit as e:  # argparse: --help (0) or a bad flag (2)
        return int(e.code or 0)


if __name__ == "__main__":
    sys.exit(main())
