"""OWTT feasibility (issue 19 groundwork): estimation only, static geometry.

    python benchmarks/owtt_feasibility.py [--runs 4] [--duration 1800] [--seed 1]

The follower holds the paper's slot at d = 13 m (formation frame, leaders at (0, -+d/2));
its true position does a random walk of 0.0025 m^2/s per axis about it (its own-motion
error: what its dead reckoning gets wrong), and the estimator is
:class:`medusa_onboard.estimation.owtt.OwttFilter` (position + clock offset + drift,
process noise the same 0.0025 m^2/s), started at the slot with 5 m per axis. Its clock
drifts at a constant +-``ppm`` (the sign drawn per run) from an offset of 0 (set at the
surface; prior 10 us). Rows:

* TDMA: a two-way range every 2 s, leaders alternating, sigma 0.2 m (the clock states
  never see a measurement: the paper's exchange through the same filter);
* OWTT: a pseudo-range every 1 s, leaders alternating, sigma 0.28 m (one frame), plus
  where the row says so a two-way range (sigma 0.2 m) from both leaders every 60 s or
  20 s.

The errors are those of the estimate's formation errors against the truth's, eps
(common mode) and delta (differential mode) [m], sampled every second after the first
60 s, rms and max over all runs.
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from medusa_onboard.estimation.owtt import OwttFilter, OwttFilterConfig  # noqa: E402
from medusa_onboard.guidance.slots import paper_slot, ranges_at  # noqa: E402

D = 13.0
C = 1500.0
Q_POS = 0.0025  # [m^2/s]
SIGMA_2WAY = 0.2
SIGMA_1WAY = 0.28
SETTLE = 60.0  # [s]
LEADERS = (2, 3)


@dataclass(frozen=True)
class Case:
    scheme: str  # "tdma" or "owtt"
    ppm: float | None  # the follower clock's drift; None: not used (tdma)
    two_way_every: float  # [s] between two-way exchanges with both leaders (0: none)
    label_two_way: str


CASES = (
    Case("tdma", None, 0.0, "every range"),
    Case("owtt", 1e-4, 0.0, "none"),
    Case("owtt", 0.1, 0.0, "none"),
    Case("owtt", 1.0, 0.0, "none"),
    Case("owtt", 1.0, 60.0, "both leaders every 60 s"),
    Case("owtt", 10.0, 60.0, "both leaders every 60 s"),
    Case("owtt", 10.0, 20.0, "both leaders every 20 s"),
)


def run(case: Case, duration: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """eps and delta errors [m] of one run, one sample a second after SETTLE."""
    slot = paper_slot(D)
    q = np.array(slot.position)
    ppm = case.ppm if case.ppm is not None else 1.0
    drift = ppm * 1e-6 * rng.choice((-1.0, 1.0))  # [s/s]
    cfg = OwttFilterConfig(q_pos=Q_POS, drift_ppm=ppm, one_way_sigma=SIGMA_1WAY,
                           two_way_sigma=SIGMA_2WAY)
    f = OwttFilter(cfg, D, slot.position, 0.0, LEADERS)
    eps_err, delta_err = [], []
    for step in range(1, int(duration) + 1):
        t = float(step)
        q = q + rng.normal(0.0, math.sqrt(Q_POS), 2)  # 1 s of the own-motion error
        true_r = ranges_at(q[0], q[1], D)
        if case.scheme == "tdma":
            if step % 2 == 0:
                i = (step // 2) % 2
                f.update_two_way(LEADERS[i], t, true_r[i] + rng.normal(0.0, SIGMA_2WAY))
        else:
            i = step % 2
            rho = true_r[i] + C * drift * t + rng.normal(0.0, SIGMA_1WAY)
            f.update_one_way(LEADERS[i], t, rho)
            if case.two_way_every and step % int(case.two_way_every) == 0:
                for j in (0, 1):
                    f.update_two_way(LEADERS[j], t, true_r[j] + rng.normal(0.0, SIGMA_2WAY))
        f.predict(t)
        if t >= SETTLE:
            est_r = f.ranges()
            eps_err.append(0.5 * (est_r[0] + est_r[1]) - 0.5 * (true_r[0] + true_r[1]))
            delta_err.append((est_r[1] - est_r[0]) - (true_r[1] - true_r[0]))
    return np.array(eps_err), np.array(delta_err)


def _ppm(p: float | None) -> str:
    if p is None:
        return "-"
    return f"{p:g} ppm" + (" (atomic)" if p <= 1e-3 else "")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=4)
    ap.add_argument("--duration", type=float, default=1800.0, help="[s] per run")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    t0 = time.perf_counter()
    print(f"# machine: {platform.machine()}, Python {platform.python_version()}; "
          f"{a.runs} runs x {a.duration:g} s per row, seeds {a.seed}..{a.seed + a.runs - 1}")
    print("| scheme | follower clock | two-way exchange | eps err rms / max | "
          "delta err rms / max |")
    print("|---|---|---|---|---|")
    for case in CASES:
        eps, delta = [], []
        for k in range(a.runs):
            e, dl = run(case, a.duration, np.random.default_rng(a.seed + k))
            eps.append(e)
            delta.append(dl)
        e, dl = np.concatenate(eps), np.concatenate(delta)
        name = "TDMA, one leader every 2 s" if case.scheme == "tdma" else "OWTT"
        print(f"| {name} | {_ppm(case.ppm)} | {case.label_two_way} | "
              f"{np.sqrt(np.mean(e ** 2)):.3f} / {np.max(np.abs(e)):.2f} | "
              f"{np.sqrt(np.mean(dl ** 2)):.3f} / {np.max(np.abs(dl)):.2f} |")
    print(f"# {time.perf_counter() - t0:.1f} s wall")


if __name__ == "__main__":
    main()
