"""The depth loop (medusa_onboard/control/depth_control.py) on the heave equation: a table.

    python benchmarks/depth_control.py [--noise 0.02] [--seed 7]

World at dt = 0.01 s: the two vertical thrusters through ``ThrusterDrive`` (0.345 s delay,
motor lag, the curve), m_w w' + (-Z_w - Z_|w|w |w|) w = tau_w - buoyancy
(``vehicle_model.Heave``), the surface as a floor (z >= 0); the controller at 10 Hz on the
depth read with Gaussian noise. Rows: the steps of the dive profile surface -> 5 -> 15 -> 5
-> surface (100 s each: time to settle within 0.3 m of the new depth, overshoot, p95 of
|z - z_d| against the flown reference and of |z - depth| from 20 s after the step), a hold
at 15 m with the real buoyancy off the model's 4 N, and a 0.1 m/s ramp 5 -> 15 m.
tests/test_depth_control.py uses :func:`fly` and asserts the figures with a margin.
"""

from __future__ import annotations

import argparse
import random
import sys
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from medusa_onboard.control.depth_control import DepthControl, DepthControlGains  # noqa: E402
from medusa_onboard.control.vehicle_model import ThrusterDrive, VehicleModel  # noqa: E402

MODEL = VehicleModel()
DT = 0.01
EVERY = 10  # controller at 10 Hz
PROFILE = ((0.0, 5.0), (100.0, 15.0), (200.0, 5.0), (300.0, 0.0))  # surface -> 5 -> 15 -> 5 -> 0

Row = tuple[float, float, float, float, bool]  # (t, z, z_d, cmd, saturated)


class HeaveWorld:
    """The simulated heave of one vehicle: ``advance(seconds, cmd)`` at dt = DT with the
    command [%] on both vertical thrusters; ``buoyancy`` [N, up] and ``thrust_scale`` (a
    weak or dead thruster pair) may change between calls. State: ``t``, ``z``, ``w``."""

    def __init__(self, z0: float = 0.0) -> None:
        hv = MODEL.heave
        self._m_w = MODEL.hull.m - hv.z_wdot
        self._d_lin, self._d_quad = -hv.z_w, -hv.z_ww
        self._drive = ThrusterDrive(MODEL.thrusters, DT)
        self.buoyancy = hv.buoyancy
        self.thrust_scale = 1.0
        self.t, self.z, self.w = 0.0, z0, 0.0

    def advance(self, seconds: float, cmd: float) -> None:
        for _ in range(round(seconds / DT)):
            self._drive.step(cmd, cmd)  # both vertical thrusters get the one command
            tau = self.thrust_scale * (self._drive.f_port + self._drive.f_stbd)
            damping = (self._d_lin + self._d_quad * abs(self.w)) * self.w
            self.w += DT * (tau - self.buoyancy - damping) / self._m_w
            self.z += DT * self.w
            self.t += DT
            if self.z < 0.0:  # floating at the surface
                self.z, self.w = 0.0, max(self.w, 0.0)


def fly(
    seconds: float,
    ref: Callable[[float], tuple[float, float]],
    buoyancy: Callable[[float], float] | None = None,
    z0: float = 0.0,
    noise: float = 0.02,
    seed: int = 7,
    gains: DepthControlGains | None = None,
) -> list[Row]:
    """Closed loop from rest at depth ``z0`` [m]; one row per controller tick."""
    world = HeaveWorld(z0)
    ctl = DepthControl(gains or DepthControlGains(), MODEL)
    rng = random.Random(seed)
    out = []
    for k in range(round(seconds / (EVERY * DT))):
        t = k * EVERY * DT
        z_ref, w_ref = ref(t)
        cmd = ctl.step(EVERY * DT, z_ref, w_ref, world.z + rng.gauss(0.0, noise))
        out.append((t, world.z, ctl.z_d, cmd, ctl.saturated))
        if buoyancy is not None:
            world.buoyancy = buoyancy(t)
        world.advance(EVERY * DT, cmd)
    return out


def profile(t: float) -> tuple[float, float]:
    """The dive profile's steps: (depth [m], rate 0)."""
    return next(d for at, d in reversed(PROFILE) if t >= at), 0.0


def ramp(t: float) -> tuple[float, float]:
    """5 m until 20 s, then 0.1 m/s down to 15 m."""
    if t < 20.0:
        return 5.0, 0.0
    z = 5.0 + 0.1 * (t - 20.0)
    return (z, 0.1) if z < 15.0 else (15.0, 0.0)


def p95(xs: list[float]) -> float:
    xs = sorted(xs)
    return xs[int(0.95 * (len(xs) - 1))]


def step_figures(rows: list[Row], at: float, prev: float, target: float) -> dict[str, float]:
    """Settle time within 0.3 m [s], overshoot [m], p95 |z - z_d| and |z - target| from 20 s."""
    seg = [(t - at, z, zd) for t, z, zd, _, _ in rows if at <= t < at + 100.0]
    sign = 1.0 if target > prev else -1.0
    return {
        "settle": max((t for t, z, _ in seg if abs(z - target) > 0.3), default=0.0),
        "overshoot": max(0.0, max(sign * (z - target) for _, z, _ in seg)),
        "p95_track": p95([abs(z - zd) for t, z, zd in seg if t >= 20.0]),
        "p95_depth": p95([abs(z - target) for t, z, _ in seg if t >= 20.0]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--noise", type=float, default=0.02, help="depth noise sigma [m]")
    ap.add_argument("--seed", type=int, default=7)
    a = ap.parse_args()
    rows = fly(400.0, profile, noise=a.noise, seed=a.seed)
    print("| case | settle 0.3 m [s] | overshoot [m] | p95 \\|z - z_d\\| from 20 s [m] "
          "| p95 \\|z - depth\\| from 20 s [m] |")
    print("|---|---|---|---|---|")
    prev = 0.0
    for at, target in PROFILE:
        f = step_figures(rows, at, prev, target)
        print(f"| step {prev:g} -> {target:g} m | {f['settle']:.1f} | {f['overshoot']:.3f} "
              f"| {f['p95_track']:.3f} | {f['p95_depth']:.3f} |")
        prev = target
    for b in (0.0, 8.0):
        hold = fly(200.0, lambda t: (15.0, 0.0), lambda t, b=b: b, 15.0, a.noise, a.seed)
        err = [abs(z - 15.0) for t, z, *_ in hold if t >= 60.0]
        print(f"| hold 15 m, buoyancy {b:g} N (model 4 N), from 60 s | - | - | - "
              f"| {p95(err):.3f} (max {max(err):.3f}) |")
    rr = fly(200.0, ramp, z0=5.0, noise=a.noise, seed=a.seed)
    err = [abs(z - ramp(t)[0]) for t, z, *_ in rr if 40.0 <= t < 200.0]
    print(f"| ramp 5 -> 15 m at 0.1 m/s, from 40 s | - | - | - | {p95(err):.3f} |")


if __name__ == "__main__":
    main()
