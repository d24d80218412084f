"""``medusa-latency``: the latency to configure on a host-timed modem link, from a
follower's ``ranges.csv`` recorded at known distances (procedure:
:mod:`medusa_onboard.acoustics.latency`).

    medusa-latency LOG_DIR/ranges.csv --distance 2=25.00 [--distance 3=24.80]
        [--sound-speed 1500] [--since T]

Prints, per leader, the number of ranges, the mean excess over the tape-measured distance
and its standard error, and the ``rx_latency`` to add on each of two like modems (and the
sum, for a follower against a modem-clock leader). Exit 2 on a bad file or flag (named).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from medusa_onboard.acoustics.latency import fit_latency


def _distance(text: str) -> tuple[int, float]:
    try:
        sysid, dist = text.split("=", 1)
        return int(sysid), float(dist)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: want SYSID=METRES, e.g. 2=25.0") from None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="medusa-latency", description=__doc__.split("\n\n")[0])
    p.add_argument("ranges", type=Path, help="the follower's ranges.csv")
    p.add_argument("--distance", type=_distance, action="append", required=True,
                   metavar="SYSID=M", help="tape-measured transducer distance to a leader")
    p.add_argument("--sound-speed", type=float, default=1500.0,
                   help="the sound speed the daemons use [m/s] (default 1500)")
    p.add_argument("--since", type=float, default=0.0,
                   help="ignore ranges before this time [s] (the start-up)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    want = dict(args.distance)
    got: dict[int, list[float]] = {k: [] for k in want}
    try:
        with args.ranges.open(newline="") as f:
            for row in csv.DictReader(f):
                leader = int(row["leader"])
                if leader in got and float(row["t"]) >= args.since:
                    got[leader].append(float(row["range"]))
    except (OSError, KeyError, ValueError) as e:
        print(f"medusa-latency: {args.ranges}: {type(e).__name__}: {e}", file=sys.stderr)
        return 2
    print(f"{'leader':>6} {'n':>5} {'bias [m]':>9} {'+-':>6} {'noise [m]':>9} "
          f"{'per end [ms]':>12} {'sum [ms]':>9}")
    status = 0
    for leader, dist in sorted(want.items()):
        try:
            fit = fit_latency(got[leader], dist, args.sound_speed)
        except ValueError as e:
            print(f"{leader:>6} {args.ranges}: {e}", file=sys.stderr)
            status = 2
            continue
        print(f"{leader:>6} {fit.n:>5} {fit.bias:>9.3f} {fit.bias_sigma:>6.3f} "
              f"{fit.spread:>9.3f} {1e3 * fit.per_end:>12.2f} {1e3 * fit.total:>9.2f}")
    print("add 'per end' to rx_latency of both modems of a pair, or 'sum' to the follower's "
          "alone when the leader's modem times its own replies (EvoLogics)")
    return status


if __name__ == "__main__":
    sys.exit(main())
