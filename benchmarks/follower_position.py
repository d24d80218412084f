"""The follower's position estimate (its GLOBAL_POSITION_INT) against ground truth.

    python benchmarks/follower_position.py [--seeds 5]

In the in-process simulator, every frame, the follower core's ``position_ned``: the
midpoint of its model of the formation (the plan's centre path at its modelled progress)
+ R(psi_f_hat) q, q its estimated position in the formation frame, what the daemon sends
as the follower's GLOBAL_POSITION_INT; against the follower's true position of the same
frame. After the mission's settle time: rms and worst horizontal error [m], the share of
frames with an estimate, and how often the error is within the estimate's 2-sigma (joint
estimator). The paper's variant has no path progress (``formation_heading = "filter"``),
hence no position: only the improved missions are rows.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl.mission import load_mission  # noqa: E402
from sitl.simulate import Simulation  # noqa: E402

MISSIONS = ("paper_lawnmower_improved", "harsh_improved")


def one(mission: str, seed: int) -> tuple[list[float], int, int, int]:
    """Errors [m] after settling, frames counted, frames with an estimate, within 2 sigma."""
    lm = load_mission(ROOT / "configs" / "missions" / f"{mission}.toml", seed=seed)
    sim = Simulation(lm)
    follower, world = sim.follower, sim.world
    errors: list[float] = []
    frames = with_est = within = 0
    settle = lm.mission.settle_time
    estimates = follower.estimates

    def recorded(t: float) -> dict[str, float]:  # called once per frame, after the tick
        nonlocal frames, with_est, within
        if t >= settle:
            frames += 1
            p = follower.position_ned(t)
            if p is not None:
                x1, y1 = world.truth_row()[1:3]
                e = math.hypot(p[0] - x1, p[1] - y1)
                errors.append(e)
                with_est += 1
                within += math.isfinite(p[2]) and e <= 2.0 * p[2]
        return estimates(t)

    follower.estimates = recorded  # type: ignore[method-assign]
    sim.run()
    return errors, frames, with_est, within


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    a = ap.parse_args()
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; seeds 1..{a.seeds}, after the settle time")
    print("| mission | seeds | rms error | p95 | worst | frames with an estimate | "
          "error within 2 sigma |")
    print("|---|---|---|---|---|---|---|")
    for mission in MISSIONS:
        errs: list[float] = []
        frames = with_est = within = 0
        for seed in range(1, a.seeds + 1):
            e, n, w, k = one(mission, seed)
            errs += e
            frames, with_est, within = frames + n, with_est + w, within + k
        errs.sort()
        rms = math.sqrt(sum(x * x for x in errs) / len(errs))
        p95 = errs[round(0.95 * (len(errs) - 1))]
        print(f"| {mission} | {a.seeds} | {rms:.2f} m | {p95:.2f} m | {errs[-1]:.2f} m | "
              f"{100 * with_est / frames:.1f} % | {100 * within / max(1, with_est):.1f} % |")


if __name__ == "__main__":
    main()
