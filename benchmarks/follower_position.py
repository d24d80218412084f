"""The follower's position estimate (its GLOBAL_POSITION_INT) against ground truth.

    python benchmarks/follower_position.py [--seeds 5]

In the in-process simulator, every frame, the follower core's ``position_ned``: the
midpoint of its model of the formation (the plan's centre path at its modelled progress)
+ R(psi_f_hat) q, q its estimated position in the formation frame, what the daemon sends
as the follower's GLOBAL_POSITION_INT; against the follower's true position of the same
frame. After the mission's settle time: rms and worst horizontal error [m], the share of
frames with an estimate, and how often the error is within the estimate's 2-sigma (joint
estimator). Beside it, the ground station's reconstruction (``medusa-monitor``,
:meth:`~medusa_onboard.monitor.fleet.FleetModel.reconstructed`): the midpoint of the two
leaders' GNSS fixes of the frame (their cores' ``nav``, GNSS noise included) + R(psi_f_hat)
q, which replaces the plan model of the midpoint by the measured one. The paper's variant
has no path progress (``formation_heading = "filter"``): its midpoint is the plan's centre
path at the plan's schedule, s = v_f t, and q the two filtered ranges trilaterated (sigma
from the range filters' variances).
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

MISSIONS = ("paper_lawnmower", "paper_lawnmower_improved", "harsh_improved")


def one(mission: str, seed: int) -> tuple[list[float], list[float], int, int, int]:
    """Errors [m] after settling of the follower's own estimate and of the ground station's
    reconstruction, frames counted, frames with an estimate, within 2 sigma."""
    lm = load_mission(ROOT / "configs" / "missions" / f"{mission}.toml", seed=seed)
    sim = Simulation(lm)
    follower, world = sim.follower, sim.world
    errors: list[float] = []
    rebuilt: list[float] = []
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
                q, psi = follower.position_estimate(t), follower.psi_f_hat
                fixes = [ld.nav for ld in sim.leaders.values()]
                if q is not None and all(n is not None and n.x is not None for n in fixes):
                    mx = 0.5 * (fixes[0].x + fixes[1].x)
                    my = 0.5 * (fixes[0].y + fixes[1].y)
                    c, s = math.cos(psi), math.sin(psi)
                    rebuilt.append(math.hypot(mx + c * q[0] - s * q[1] - x1,
                                              my + s * q[0] + c * q[1] - y1))
        return estimates(t)

    follower.estimates = recorded  # type: ignore[method-assign]
    sim.run()
    return errors, rebuilt, frames, with_est, within


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    a = ap.parse_args()
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; seeds 1..{a.seeds}, after the settle time")
    print("| mission | seeds | rms error | p95 | worst | frames with an estimate | "
          "error within 2 sigma | on the leaders' fixes: rms | p95 | worst |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for mission in MISSIONS:
        errs: list[float] = []
        rebuilt: list[float] = []
        frames = with_est = within = 0
        for seed in range(1, a.seeds + 1):
            e, r, n, w, k = one(mission, seed)
            errs += e
            rebuilt += r
            frames, with_est, within = frames + n, with_est + w, within + k
        print(f"| {mission} | {a.seeds} | {_stats(errs)[0]} | {_stats(errs)[1]} | "
              f"{_stats(errs)[2]} | {100 * with_est / frames:.1f} % | "
              f"{100 * within / max(1, with_est):.1f} % | {' | '.join(_stats(rebuilt))} |")


def _stats(errors: list[float]) -> tuple[str, str, str]:
    """rms, p95 and worst of ``errors`` [m], formatted."""
    e = sorted(errors)
    rms = math.sqrt(sum(x * x for x in e) / len(e))
    return f"{rms:.2f} m", f"{e[round(0.95 * (len(e) - 1))]:.2f} m", f"{e[-1]:.2f} m"


if __name__ == "__main__":
    main()
