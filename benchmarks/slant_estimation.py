"""Estimation on slant ranges (issue 17): the follower under water, estimators alone.

    python benchmarks/slant_estimation.py [--seeds 10]

A true follower in the formation frame (d = 13 m, leaders at (0, -+d/2)), on the formation
heading with a surge that wanders about the formation speed (+-0.05 m/s) and a heading
about it (+-0.08 rad), no current; a slant range every 2 s (leaders alternating), 0.3 m
noise, its depth offset read with 5 cm noise; 10 Hz steps. Position errors [m] are rms
over 60-120 s, then over the seeds.

Table 1, at the goal's neighbourhood (start 1 m ahead and 1.5 m to port of it), for dz =
0, 5, 10, 20, 30 m below the leaders' transducers: the joint estimator given dz
(``update(..., dz, dz_var)``), the same told dz = 0 (the surface assumption), and the
paper's path with the projection (each slant range to the horizontal with
``slant.horizontal``, its sigma ``slant.horizontal_sigma`` into the range filter, the two
filtered ranges trilaterated). r/h is the noise amplification at the goal.

Table 2, straight under leader 2 (h = 0) at dz = 10 m, the joint estimator started 0.5-2.2
m off with 2 m per axis, 200 s, 4 x seeds runs: the mean and worst NEES of the final
position (2 degrees of freedom: a consistent filter averages 2), the smallest qx sigma
against the one leader 2's ranges justify (``horizontal_sigma`` of their mean), and NaNs;
with and without the second-order term of ``slant.measurement_variance`` (as the joint
estimator calls it).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import medusa_onboard.estimation.joint as joint  # noqa: E402
from medusa_onboard.estimation.joint import JointConfig, JointInputs, JointRangeFilter  # noqa: E402
from medusa_onboard.estimation.range_filter import CVFilterConfig, HybridCVFilter  # noqa: E402
from medusa_onboard.estimation.slant import horizontal, horizontal_sigma  # noqa: E402
from medusa_onboard.estimation.trilateration import trilaterate  # noqa: E402

D, VF, SIGMA, SIGMA_DZ = 13.0, 0.5, 0.3, 0.05
L = math.sqrt(3.0) / 2.0 * D
ANCHOR = {2: (0.0, -D / 2), 3: (0.0, D / 2)}


def inputs(t: float) -> JointInputs:
    return JointInputs(VF + 0.05 * math.sin(t / 7.0), 0.08 * math.sin(t / 11.0), 0.0, 0.0)


def simulate(q0: tuple[float, float], dz: float, seed: int, t_end: float,
             joint_filter: JointRangeFilter | None, told: float | None = None,
             paper: bool = False) -> tuple[list[float], np.ndarray]:
    """Errors [m] of the estimate at every step from 60 s on, and the final true q."""
    rng = np.random.default_rng(seed)
    q = np.array(q0, float)
    filters = {i: HybridCVFilter(CVFilterConfig()) for i in ANCHOR} if paper else {}
    errors: list[float] = []
    for k in range(round(t_end * 10)):
        t = k / 10.0
        inp = inputs(t)
        if joint_filter is not None:
            joint_filter.step(t, inp)
        if k % 20 == 0:
            leader = 2 if (k // 20) % 2 == 0 else 3
            z = math.hypot(math.dist(q, ANCHOR[leader]), dz) + SIGMA * rng.standard_normal()
            dz_read = (dz if told is None else told) + SIGMA_DZ * rng.standard_normal() * (dz != 0)
            if joint_filter is not None:
                joint_filter.update(leader, t, z, dz_read, SIGMA_DZ**2 if dz else 0.0)
            else:
                s = horizontal_sigma(z, dz_read, CVFilterConfig().measurement_sigma, SIGMA_DZ)
                filters[leader].update(t, horizontal(z, dz_read), s)
        if t >= 60.0:
            if joint_filter is not None:
                est = joint_filter.state(t)[:2]
            else:
                z2, z3 = (filters[i].estimate(t)[0] for i in (2, 3))
                tri = trilaterate(z2, z3, D)
                est = np.array(tri[:2]) if tri is not None else np.full(2, math.nan)
            errors.append(float(np.hypot(*(est - q))))
        rel = inp.heading - inp.psi_f
        q = q + 0.1 * np.array([inp.surge * math.cos(rel) - VF, inp.surge * math.sin(rel)])
    return errors, q


def rms(values: list[float]) -> float:
    return math.sqrt(float(np.mean(np.square(values))))


def started_at(q: tuple[float, float], cov: float | None = None) -> JointRangeFilter:
    f = JointRangeFilter(JointConfig(), D, VF)
    if cov is None:
        f.start(0.0, inputs(0.0))
    else:
        f.start(0.0, inputs(0.0), position=q, cov=np.eye(2) * cov, heard={2: 0.0, 3: 0.0})
    return f


def table_depth(seeds: int) -> None:
    print("| dz [m] | r/h at the goal | joint, given dz [m] | joint, told dz = 0 [m] "
          "| projected, range filters [m] |")
    print("|---:|---:|---:|---:|---:|")
    q0 = (-L + 1.0, -1.5)
    for dz in (0.0, 5.0, 10.0, 20.0, 30.0):
        given, flat, paper = [], [], []
        for seed in range(seeds):
            given.append(rms(simulate(q0, dz, seed, 120.0, started_at(q0))[0]))
            flat.append(rms(simulate(q0, dz, seed, 120.0, started_at(q0), told=0.0)[0]))
            paper.append(rms(simulate(q0, dz, seed, 120.0, None, paper=True)[0]))
        print(f"| {dz:g} | {math.hypot(D, dz) / D:.2f} | {np.mean(given):.2f} "
              f"| {np.mean(flat):.2f} | {np.mean(paper):.2f} |")


def first_order(sigma: float, r: float, H: np.ndarray, P: np.ndarray, dz: float,
                dz_var: float) -> float:
    """measurement_variance without its second-order term (the comparison of table 2)."""
    return sigma**2 + (dz / r) ** 2 * dz_var


OFFSETS = ((1.5, 0.5), (-2.0, 1.0), (0.5, 0.0), (-1.0, -0.5))  # the start's error [m]


def table_vertical(seeds: int) -> None:
    print("| variant | mean NEES | worst NEES | smallest qx sigma [m] | justified [m] | NaN |")
    print("|---|---:|---:|---:|---:|---:|")
    full = joint.measurement_variance
    for name, variance in (("second-order term (default)", full), ("first order only",
                                                                   first_order)):
        joint.measurement_variance = variance
        nees, sd_x, nan, n2 = [], [], 0, 0
        for seed in range(seeds):
            off = OFFSETS[seed % len(OFFSETS)]
            truth = ANCHOR[2]
            f = started_at((truth[0] + off[0], truth[1] + off[1]), cov=4.0)
            _, q = simulate(truth, 10.0, seed, 200.0, f)
            x, P = f.state(199.9)[:2], f.covariance()[:2, :2]
            if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
                nan += 1
                continue
            err = x - q
            nees.append(float(err @ np.linalg.solve(P, err)))
            sd_x.append(math.sqrt(P[0, 0]))
            n2 = f.leader_stats(2).fused
        joint.measurement_variance = full
        just = horizontal_sigma(10.0, 10.0, SIGMA / math.sqrt(n2), 0.0)
        print(f"| {name} | {np.mean(nees):.2f} | {max(nees):.1f} | {min(sd_x):.2f} "
              f"| {just:.2f} | {nan} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    args = ap.parse_args()
    table_depth(args.seeds)
    print()
    table_vertical(4 * args.seeds)


if __name__ == "__main__":
    main()
