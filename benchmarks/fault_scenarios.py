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

Then one table of the issue-16 scenarios (:data:`ISSUE16`, columns of
``benchmarks/fault_scoring.py``), a row per scenario, worst over the seeds (closest
approach: the least), the mode sequence of seed 1: one leader silent 180 s, gone for good,
a bursty link to it for 150 s, an outlier storm of 60 s on both, its clock stepped +30 s and
-30 s, both leaders gone (``both_gone``: ``fault_leaders_lost.toml``).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from fault_scoring import recovery, score_fault  # benchmarks/ is on sys.path

from sitl.results.metrics import formation_heading, true_errors
from sitl.simulate import simulate_mission

MISSIONS = Path(__file__).resolve().parent.parent / "configs" / "missions"
SQRT3_2 = math.sqrt(3.0) / 2.0


def _window(t: np.ndarray, a: float, b: float) -> np.ndarray:
    return (t >= a) & (t <= b)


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
    return {"recovered_s": recovery(f["t"], ok, 420.0),
            "max_eps_during": float(np.abs(eps[_window(f["t"], 300.0, 420.0)]).max())}


SCENARIOS = {
    "leader_silent": (leader_silent, {"during_eps": 5.0, "during_delta": 5.0,
                                      "after_eps": 2.0, "after_delta": 2.0}),
    "leaders_lost": (leaders_lost, {"to_lost_s": 15.0, "growth_m": 20.0,
                                    "last60_change_m": 1.0}),
    "loss_burst": (loss_burst, {"recovered_s": 60.0}),
}


KEEP = max(0.4 * 13.0, 4.0)  # [m] the distance to keep to any vehicle
ISSUE16: dict[str, tuple[float, float | None, dict[str, float]]] = {
    # mission stem after fault_ (both_gone: fault_leaders_lost), start, end (None: for good),
    # targets
    "leader_silent_180": (300.0, 480.0, {"during_eps": 3.0, "during_delta": 3.0,
                                         "after_eps": 2.0, "after_delta": 2.0}),
    "leader_gone": (300.0, None, {"pause_s": 60.0}),
    "leader_lossy": (300.0, 450.0, {"during_eps": 3.0, "during_delta": 3.0,
                                    "after_eps": 2.0, "after_delta": 2.0}),
    "outlier_storm": (300.0, 360.0, {"during_eps": 5.0, "during_delta": 5.0,
                                     "after_eps": 5.0, "after_delta": 5.0, "lost_n": 0.0}),
    "clock_jump_ahead": (300.0, 360.0, {"during_eps": 3.0, "during_delta": 3.0,
                                        "after_eps": 2.0, "after_delta": 2.0}),
    "clock_jump_back": (300.0, 360.0, {"during_eps": 3.0, "during_delta": 3.0,
                                       "after_eps": 2.0, "after_delta": 2.0}),
    "both_gone": (300.0, None, {"moved_m": 20.0}),
}
"""The clock jumps have no end: "during" is their first 60 s, "after" 60-120 s later."""
COLUMNS = ("during_eps", "during_delta", "after_eps", "after_delta", "closest_2", "closest_3",
           "recover_s", "pause_s", "moved_m", "lost_n")


def issue16(job: tuple[str, int]) -> tuple[str, int, dict[str, float | str]]:
    name, seed = job
    start, end, _ = ISSUE16[name]
    stem = "leaders_lost" if name == "both_gone" else name
    r = simulate_mission(str(MISSIONS / f"fault_{stem}.toml"), seed=seed)
    return name, seed, score_fault(r.truth, r.modes, start, end)


def print_issue16(results: list[tuple[str, int, dict]]) -> None:
    print("### issue 16 scenarios (worst over the seeds; closest approach: the least)\n")
    print("| scenario | " + " | ".join(COLUMNS) + " | verdict | modes (seed 1) |")
    print("|---" * (len(COLUMNS) + 3) + "|")
    for name, (_, _, targets) in ISSUE16.items():
        rows = [m for n, _, m in sorted(results, key=lambda x: x[1]) if n == name]
        worst = {k: (min if k.startswith("closest") else max)(float(m[k]) for m in rows)
                 for k in COLUMNS}
        targets = {**targets, "closest_2": KEEP, "closest_3": KEEP}
        miss = [k for k, v in targets.items()
                if (worst[k] < v if k.startswith("closest") else not worst[k] <= v)]
        verdict = "ok" if not miss else "MISS " + ", ".join(miss)
        print(f"| {name} | " + " | ".join(f"{worst[k]:.2f}" for k in COLUMNS)
              + f" | {verdict} | {rows[0]['modes']} |")
    print(f"\ntargets: closest approach >= {KEEP:.1f} m everywhere; the rest per scenario in "
          "ISSUE16 (nan: not defined for a fault for good)\n")


def _run(job: tuple[str, int]) -> tuple[str, int, dict[str, float]]:
    name, seed = job
    if name in ISSUE16:
        return issue16(job)
    return name, seed, SCENARIOS[name][0](seed)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--only-issue16", action="store_true", help="only the issue-16 table")
    args = ap.parse_args()
    names = [*([] if args.only_issue16 else SCENARIOS), *ISSUE16]
    jobs = [(n, s) for n in names for s in range(1, args.seeds + 1)]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(_run, jobs))
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; seeds 1..{args.seeds}\n")
    for name, (_, targets) in SCENARIOS.items():
        rows = [(s, m) for n, s, m in results if n == name]
        if not rows:
            continue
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
    print_issue16([r for r in results if r[0] in ISSUE16])


if __name__ == "__main__":
    main()
