"""``medusa-sitl``: run missions in simulation.

    medusa-sitl simulate MISSION.toml --out DIR [--seed N]
    medusa-sitl run MISSION.toml --out DIR [--seed N] [--realtime | --speed X] [--port-base B]

Exit codes: 0 the mission's pass criteria hold, 1 they fail, 2 bad configuration.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tqdm import tqdm

from medusa_onboard.common.config import ConfigError
from sitl.mission import load_mission
from sitl.results.metrics import check_criteria
from sitl.results.outputs import write_run

EXIT_PASS, EXIT_FAIL, EXIT_CONFIG = 0, 1, 2


def _simulate(args: argparse.Namespace) -> int:
    from sitl.simulate import Simulation

    lm = load_mission(args.mission, seed=args.seed)
    m = lm.mission
    sim = Simulation(lm)
    with tqdm(total=round(m.duration), unit="sim s", disable=args.quiet, file=sys.stderr,
              desc=f"{m.name} seed {m.seed}", bar_format="{l_bar}{bar}| {n:.0f}/{total} sim s "
              "[{elapsed}<{remaining}]") as bar:
        def progress(t: float) -> None:
            bar.update(t - bar.n)

        res = sim.run(progress)
        bar.update(res.metrics["sim_seconds"] - bar.n)
    return _finish(res, lm, args)


def _run(args: argparse.Namespace) -> int:
    from sitl.multiprocess.run import run_mission

    lm = load_mission(args.mission, seed=args.seed)
    beside = lm.file.parent.parent / "vehicles"
    vehicles = Path(args.vehicles or (beside if beside.is_dir() else "configs/vehicles"))
    speed = 1.0 if args.realtime else args.speed
    try:
        res = run_mission(lm, Path(args.out), lm.mission.seed, args.port_base, speed, vehicles,
                          progress=not args.quiet)
    except RuntimeError as e:
        print(f"medusa-sitl: {e}", file=sys.stderr)
        return EXIT_FAIL
    return _finish(res, lm, args)


def _finish(res, lm, args: argparse.Namespace) -> int:
    """Pass criteria, outputs and the one-line summary, the same for both shells."""
    m = lm.mission
    res.metrics["seed"] = m.seed
    res.metrics["mission"] = m.name
    failed = check_criteria(res.metrics, m.criteria)
    res.metrics["passed"] = not failed
    res.metrics["failed_criteria"] = failed
    write_run(res, lm, Path(args.out), figures=not args.no_figures)
    mt = res.metrics
    print(
        f"{m.name} seed {m.seed}: eps_rms {mt['eps_rms']:.3f} m, eps_max {mt['eps_max']:.3f} m, "
        f"delta_p95 {mt['delta_p95']:.3f} m, delta_max {mt['delta_max']:.3f} m, "
        f"ranges {mt['ranges_ok']}/{mt['ranges_requested']}, "
        f"{mt['real_time_factor']:.0f}x real time -> {'PASS' if not failed else 'FAIL'}"
    )
    for f in failed:
        print(f"  failed: {f}")
    print(f"outputs in {args.out}")
    return EXIT_PASS if not failed else EXIT_FAIL


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="medusa-sitl", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("simulate", help="deterministic in-process simulation of a mission")
    s.add_argument("mission", help="mission TOML file (configs/missions/)")
    s.add_argument("--out", required=True, help="output folder")
    s.add_argument("--seed", type=int, default=None, help="override the mission's seed")
    s.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=_simulate)
    r = sub.add_parser("run", help="multi-process SITL: the world and three onboard daemons")
    r.add_argument("mission", help="mission TOML file (configs/missions/)")
    r.add_argument("--out", required=True, help="output folder")
    r.add_argument("--seed", type=int, default=None, help="override the mission's seed")
    pace = r.add_mutually_exclusive_group()
    pace.add_argument("--realtime", action="store_true", help="pace to the wall clock")
    pace.add_argument("--speed", type=float, default=0.0,
                      help="pace to X times real time (default 0: lockstep, as fast as possible)")
    r.add_argument("--port-base", type=int, default=14600,
                   help="UDP ports derive from this and the system id (several runs need "
                   "bases at least 100 apart)")
    r.add_argument("--vehicles", default=None,
                   help="folder of vehicle configs (default: ../vehicles beside the mission, "
                   "else configs/vehicles)")
    r.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=_run)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as e:
        print(f"medusa-sitl: configuration error: {e}", file=sys.stderr)
        return EXIT_CONFIG
    except KeyboardInterrupt:  # children were stopped on the way out
        print("medusa-sitl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
