"""How well the EvoLogics driver's host <-> modem clock map tracks the modem's clock.

    python benchmarks/evologics_clock.py [--seeds N]

Simulated ``AT?CLOCK`` reads every 5 s (the driver's default ``clock_period``), a window
of 32: the command's way to the modem and the answer's way back each take an exponential
latency of the mean in the row, and one read in five is stalled 50 ms more on its way out
(host scheduling). The modem clock runs ``offset + (1 + 40 ppm) t``. For each latency the
table gives, over the seeds, the median / 95th percentile / largest error of the drift
estimate [ppm] and of the modem time predicted 5 s after the last read (just before the
next one) [ms]. The map only places modem instants on the host clock (a packet's
``t_rx_start``, a ping's IMS time when no modem time is given); a range measured on the
modem clock does not go through it.
"""

from __future__ import annotations

import argparse
import random
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from medusa_onboard.links.modem.evologics.clock_map import ClockMap  # noqa: E402

DRIFT = 40e-6
OFFSET = 1234.5


def reads(rng: random.Random, n: int, mean_latency: float, drift: float = DRIFT,
          offset: float = OFFSET, period: float = 5.0) -> list[tuple[float, float, float]]:
    """``n`` reads (t_sent, t_recv, modem) [s], as the module docstring describes."""
    out = []
    for k in range(n):
        t_sent = k * period
        up = rng.expovariate(1 / mean_latency) + (0.05 if rng.random() < 0.2 else 0.0)
        t_read = t_sent + up
        out.append((t_sent, t_read + rng.expovariate(1 / mean_latency),
                    offset + (1.0 + drift) * t_read))
    return out


def errors(seed: int, mean_latency: float) -> tuple[float, float]:
    """(|drift error| [ppm], |prediction error 5 s after the last read| [ms])."""
    cmap = ClockMap()
    samples = reads(random.Random(seed), 32, mean_latency)
    for s in samples:
        cmap.add(*s)
    t = samples[-1][0] + 5.0
    predicted = cmap.to_modem(t) - (OFFSET + (1.0 + DRIFT) * t)
    return abs(cmap.drift - DRIFT) * 1e6, abs(predicted) * 1e3


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=1000)
    args = p.parse_args()
    print(f"{'latency each way':<18}{'drift err ppm med/95%/max':>28}"
          f"{'time err ms med/95%/max':>28}")
    print("-" * 74)
    for mean in (0.0005, 0.002, 0.02):
        d, e = zip(*(errors(s, mean) for s in range(args.seeds)), strict=True)
        d, e = sorted(d), sorted(e)
        q = [len(d) // 2, int(len(d) * 0.95), len(d) - 1]
        print(f"{mean * 1e3:>8.1f} ms        "
              f"{'/'.join(f'{d[i]:.1f}' for i in q):>28}"
              f"{'/'.join(f'{e[i]:.2f}' for i in q):>28}")


if __name__ == "__main__":
    main()
