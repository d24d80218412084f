"""Cost of the world under water: one HeaveDynamics step (diving, and floating idle at the
surface) and one World step (three vehicles' horizontal dynamics plus the follower's
heave; diving, and a surface mission), and the heave's share of it.

    python benchmarks/heave_cost.py [--steps 200000] [--repeat 5]

Prints a table: median over ``--repeat`` timings of ``--steps`` steps each [us/step].
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

from medusa_onboard.control.vehicle_model import VehicleModel
from medusa_onboard.guidance.paths import path_from_config
from sitl.mission import load_mission
from sitl.physics.dynamics import MedusaDynamics
from sitl.physics.heave import HeaveDynamics
from sitl.world import World, start_poses

ROOT = Path(__file__).resolve().parents[1]


def per_step(step, n: int, repeat: int) -> float:
    """Median wall time [us] of one call of ``step(k)`` over ``repeat`` runs of ``n``."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for k in range(n):
            step(k)
        times.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    model = VehicleModel()
    heave = HeaveDynamics(model, z=10.0)
    horiz = MedusaDynamics(model, 0.0, 0.0, 0.0)
    lm = load_mission(ROOT / "configs" / "missions" / "paper_lawnmower.toml")
    centre = path_from_config(lm.mission.path)
    idle = HeaveDynamics(model)
    worlds = []
    for vert in (23.6, 0.0):
        w = World(lm.mission, start_poses(lm, centre), centre)
        w.cmds = {i: (40.0, 42.0, vert) for i in w.cmds}
        worlds.append(w)
    rows = [
        ("HeaveDynamics.step, diving", per_step(lambda k: heave.step(23.6), a.steps, a.repeat)),
        ("HeaveDynamics.step, idle at the surface",
         per_step(lambda k: idle.step(0.0), a.steps, a.repeat)),
        ("MedusaDynamics.step", per_step(lambda k: horiz.step(40.0, 42.0), a.steps, a.repeat)),
        ("World.step, follower diving",
         per_step(lambda k: worlds[0].step(), a.steps // 3, a.repeat)),
        ("World.step, surface mission",
         per_step(lambda k: worlds[1].step(), a.steps // 3, a.repeat)),
    ]
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; {a.steps} steps, median of {a.repeat}")
    print("| step | us per step |")
    print("|---|---|")
    for name, us in rows:
        print(f"| {name} | {us:.2f} |")
    print(f"# heave share of a World step: diving {100 * rows[0][1] / rows[3][1]:.0f} %, "
          f"surface {100 * rows[1][1] / rows[4][1]:.0f} %")


if __name__ == "__main__":
    main()
