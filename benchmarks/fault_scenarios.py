"""Fault scenarios of the in-process simulator, scored on ground truth against issue 9's targets.

    python benchmarks/fault_scenarios.py [--seeds 10] [--workers 2]

Runs ``configs/missions/fault_{leader_silent,leaders_lost,loss_burst}.toml`` (faults that
``medusa-sitl simulate`` injects; the process faults are in ``benchmarks/fault_run.py``)
for seeds 1..N and prints one markdown table per scenario, a row per seed and a worst row:

- leader_silent (leader 2's modem silent 300-330 s): max |eps|, |delta| during the fault
  (target < 5 m) and from 60 s after it ends to 60 s later (target <= 2 m);
- leaders_lost (both modems silent from 300 s): seconds from the fault to the follower's
  ``lost`` (target <= 15 s); growth of its distance to the formation position it last knew
  (its goal, from the leaders' true positions at the fault's start) before its thrusters
  stop (target <= 20 m); that distance's change over the last 60 s of the run ("then
  holds": a stopped vehicle without current, < 1 m);
- loss_burst (every frame lost 300-420 s): seconds from the channel's return until |eps|,
  |delta| are within 2 m and stay there for 30 s (target <= 60 s).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from sitl.results.metrics import formation_heading, true_errors
from sitl.simulate import simulate_mission

MISSIONS = Path(__file__).resolve().parent.parent / "configs" / "missions"
SQRT3_2 = math.sqrt(3.0) / 2.0


def _window(t: np.ndarray, a: float, b: float) -> np.ndarray:
    return (t >= a) & (t <= b)


def _recovery(t: np.ndarray, ok: np.ndarray, t0: float, hold: float = 30.0) -> float:
    """Seconds after ``t0`` until ``ok`` holds for ``hold`` s without a break (inf never)."""
    start = None
    for ti, oi in zip(t[t >= t0], ok[t >= t0], strict=True):
        if not oi:
            start = None
        elif start is None:
            start = ti
        if start is not None and ti - start >= hold:
            return start - t0
    return math.inf


def leader_silent(seed: int) -> dict[str, float]:
    r = simulate_mission(str(MISSIONS / "fault_leader_silent.toml"), seed=seed)
    f = r.truth
    eps, delta = true_errors(f, 13.0)
    t = f["t"]
    during = _window(t, 300.0, 330.0)
    after = _window(t, 390.0, 450.0)
    return {"during_eps": np.abs(eps[during]).max(), "during_delta": np.abs(delta[during]).max(),
            "after_eps": np.abs(eps[after]).max(), "after_delta": np.abs(delta[after]).max()}


def leaders_lost(seed: int) -> dict[str, float]:
    r = simulate_mission(str(MISSIONS / "fault_leaders_lost.toml"), seed=seed)
    f = r.truth
    t = f["t"]
    lost = [m[0] for m in r.modes if m[1] == 1 and m[2] == "lost" and m[0] >= 300.0]
    k = int(np.searchsorted(t, 300.0))
    hdg = formation_heading(f)[k]
    goal = (0.5 * (f["x2"][k] + f["x3"][k]) - SQRT3_2 * 13.0 * math.cos(hdg),
            0.5 * (f["y2"][k] + f["y3"][k]) - SQRT3_2 * 13.0 * math.sin(hdg))
    dist = np.hypot(f["x1"] - goal[0], f["y1"] - goal[1])
    stopped = np.nonzero((t > 300.0) & (np.abs(f["u1"]) < 0.02))[0]
    k_stop = int(stopped[0]) if len(stopped) else len(t) - 1
    last = t >= t[-1] - 60.0
    return {"to_lost_s": (lost[0] - 300.0) if lost else math.inf,
            "growth_m": dist[k:k_stop + 1].max() - dist[k],
            "stopped_at_s": t[k_stop] - 300.0,
            "last60_change_m": dist[last].max() - dist[last].min()}


def loss_burst(seed: int) -> dict[str, float]:
    r = simulate_mission(str(MISSIONS / "fault_loss_burst.toml"), seed=seed)
    f = r.truth
    eps, delta = true_errors(f, 13.0)
    ok = (np.abs(eps) <= 2.0) & (np.abs(delta) <= 2.0)
    return {"recovered_s": _recovery(f["t"], ok, 420.0),
            "max_eps_during": float(np.abs(eps[_window(f["t"], 300.0, 420.0)]).max())}


SCENARIOS = {
    "leader_silent": (leader_silent, {"during_eps": 5.0, "during_delta": 5.0,
                                      "after_eps": 2.0, "after_delta": 2.0}),
    "leaders_lost": (leaders_lost, {"to_lost_s": 15.0, "growth_m": 20.0,
                                    "last60_change_m": 1.0}),
    "loss_burst": (loss_burst, {"recovered_s": 60.0}),
}


def _run(job: tuple[str, int]) -> tuple[str, int, dict[str, float]]:
    name, seed = job
    return name, seed, SCENARIOS[name][0](seed)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    args = ap.parse_args()
    jobs = [(n, s) for n in SCENARIOS for s in range(1, args.seeds + 1)]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(_run, jobs))
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; seeds 1..{args.seeds}\n")
    for name, (_, targets) in SCENARIOS.items():
        rows = [(s, m) for n, s, m in results if n == name]
        keys = list(rows[0][1])
        print(f"### {name}\n\n| seed | " + " | ".join(keys) + " |")
        print("|---" * (len(keys) + 1) + "|")
        for s, m in rows:
            print(f"| {s} | " + " | ".join(f"{m[k]:.2f}" for k in keys) + " |")
        worst = {k: max(m[k] for _, m in rows) for k in keys}
        print("| **worst** | " + " | ".join(f"{worst[k]:.2f}" for k in keys) + " |")
        verdict = ", ".join(f"{k} {worst[k]:.2f} {'<=' if worst[k] <= v else '>'} {v:g}"
                            f" {'ok' if worst[k] <= v else 'MISS'}"
                            for k, v in targets.items())
        print(f"\ntargets: {verdict}\n")


if __name__ == "__main__":
    main()
