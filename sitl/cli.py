"""``medusa-sitl``: run missions in simulation.

    medusa-sitl simulate MISSION.toml --out DIR [--seed N]

Exit codes: 0 the mission's pass criteria hold, 1 they fail, 2 bad configuration.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tqdm import tqdm

from medusa_onboard.config import ConfigError

from .metrics import check_criteria
from .mission import load_mission
from .outputs import write_run

EXIT_PASS, EXIT_FAIL, EXIT_CONFIG = 0, 1, 2


def _simulate(args: argparse.Namespace) -> int:
    from .simulate import Simulation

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
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as e:
        print(f"medusa-sitl: configuration error: {e}", file=sys.stderr)
        return EXIT_CONFIG


if __name__ == "__main__":
    sys.exit(main())
