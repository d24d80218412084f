"""Issue 19's K x scheme campaign: K = 1, 2, 4, 6 followers on tdma, broadcast and owtt,
and owtt against the follower clock's drift, with its table and figure.

    nice python benchmarks/fleet_campaign.py --out DIR [--seeds 10] [--workers 2]
    python benchmarks/fleet_campaign.py --out DIR --report     # no runs: table + figure

Each group is one ``medusa-sitl sweep`` (one process per run, resumable: a second call
with the same DIR runs only what is missing) over four mission files, DIR/<group>/:

* tdma: fleet_k1, fleet_tdma_k2, fleet_k4, fleet_k6 (.toml);
* broadcast, owtt: fleet_k{1,2,4,6}_{broadcast,owtt}.toml (the same slots and tuning);
* drift: fleet_k4_owtt_0p1ppm.toml and fleet_k4_owtt_10ppm.toml (every follower's clock
  0.1 / 10 ppm fast, the estimator's drift prior 1 / 10 ppm); the 1 ppm point is the owtt
  group's K = 4 (fleet_k4_owtt.toml), not run twice.

Scored on ground truth after the settle time, per run its worst follower; per cell the
worst run: eps_rms (and its median over the runs), delta_p95, max |eps| and max |delta|
[m]; the update period per follower [s] (mean time between two ranges of the same leader
in its range log, the worst leader; the mean over the cell's followers and runs, and the
worst); the closest approach of any two vehicles over the whole run [m] (the least over
the cell); the runs that passed the mission's criteria (every follower's and the closest
approach's), and those that met issue 19's targets (every follower eps_rms <= 0.2 m,
delta_p95 <= 0.6 m, max |eps| and |delta| <= 1.5 m after settle, closest approach >= 4 m).
A refused mission (a configuration error) is a cell of its own. Prints the markdown
tables; writes the figure (``--figure``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from medusa_onboard.common.config import ConfigError  # noqa: E402
from sitl.mission import load_mission  # noqa: E402
from sitl.results.fleet import closest_approach  # noqa: E402
from sitl.results.outputs import MISSION_FILE  # noqa: E402

MISSIONS = ROOT / "configs" / "missions"
KS = (1, 2, 4, 6)
SCHEMES = ("tdma", "broadcast", "owtt")
GROUPS = {
    "tdma": ("fleet_k1", "fleet_tdma_k2", "fleet_k4", "fleet_k6"),
    "broadcast": tuple(f"fleet_k{k}_broadcast" for k in KS),
    "owtt": tuple(f"fleet_k{k}_owtt" for k in KS),
    "drift": ("fleet_k4_owtt_0p1ppm", "fleet_k4_owtt_10ppm"),
}
TDMA = {"ranging": {"scheme": "tdma"}}
"""The tdma group's override (``--set ranging.scheme=tdma``): fleet_k6.toml is broadcast
(the plan refuses tdma at K = 6), the others are tdma already."""
DRIFT = {"fleet_k4_owtt_0p1ppm": 0.1, "fleet_k4_owtt": 1.0, "fleet_k4_owtt_10ppm": 10.0}
TARGETS = {"eps_rms": 0.2, "delta_p95": 0.6, "eps_max": 1.5, "delta_max": 1.5}
MIN_APPROACH = 4.0  # [m] issue 19's closest approach of any pair, every run
FIGURE = ROOT / "docs" / "figures" / "fleet_campaign.png"


def run_groups(out: Path, groups: list[str], seeds: int, workers: int) -> None:
    """One ``medusa-sitl sweep`` per group into ``out/<group>`` (resumes what is there)."""
    for g in groups:
        files = [str((MISSIONS / f"{m}.toml").relative_to(ROOT)) for m in GROUPS[g]]
        sets = ["--set", "ranging.scheme=tdma"] if g == "tdma" else []
        cmd = [sys.executable, "-m", "sitl.cli", "sweep", *files, *sets, "--seeds", str(seeds),
               "--workers", str(workers), "--out", str(out / g)]
        print(f"# {g}: {' '.join(cmd[1:])}", file=sys.stderr, flush=True)
        subprocess.run(cmd, cwd=ROOT, check=False)  # exit 1 = some run failed: a result


def _truth(path: Path) -> np.ndarray:
    return np.genfromtxt(path, delimiter=",", names=True)


def current(folder: Path, name: str, seed: int, overrides: dict | None) -> bool:
    """The run in ``folder`` is of mission ``name`` as its file is now (an older run of an
    edited mission is not counted: the sweep will run it again)."""
    try:
        done = tomllib.loads((folder / MISSION_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return done == load_mission(MISSIONS / f"{name}.toml", seed=seed,
                                overrides=overrides).data


def refusal(name: str, overrides: dict | None) -> str | None:
    """Why the plan refuses mission ``name`` (with ``overrides``), or None."""
    try:
        load_mission(MISSIONS / f"{name}.toml", overrides=overrides)
    except ConfigError as e:
        return f"refused: {str(e).split(': ', 1)[-1]}"
    return None


def load_runs(out: Path) -> dict[str, list[dict]]:
    """Every finished run's metrics under ``out``, by mission stem; a run that could not
    run (``error.txt``, no metrics) is ``{"error": its first line}``."""
    runs: dict[str, list[dict]] = {}
    for folder in sorted(out.glob("*/runs/*")):
        if folder.name.startswith("."):
            continue
        parts = dict(p.split("=", 1) for p in folder.name.split("__"))
        name = parts["mission"]
        over = TDMA if "ranging.scheme" in parts else None
        if over:
            name = f"{name}+tdma"
        if not current(folder, parts["mission"], int(parts["seed"]), over):
            continue
        if (folder / "metrics.json").is_file():
            m = json.loads((folder / "metrics.json").read_text())
            if "closest_approach_min" not in m:  # one follower: scored as before
                m.update(closest_approach(_truth(folder / "truth.csv"), (1,), (2, 3),
                                          m.get("settle_time", 60.0)))
        else:
            err = (folder / "error.txt").read_text().strip().splitlines() \
                if (folder / "error.txt").is_file() else ["no metrics"]
            m = {"error": err[-1]}
        runs.setdefault(name, []).append(m)
    return runs


def _followers(m: dict) -> list[dict]:
    return list(m["followers"].values()) if "followers" in m else [m]


def met_targets(m: dict) -> bool:
    """Issue 19's targets (module doc) in run ``m``."""
    return m["closest_approach_min"] >= MIN_APPROACH and all(
        f[k] <= v for f in _followers(m) for k, v in TARGETS.items())


def cell(runs: list[dict]) -> dict:
    """A cell of the table: the worst over its runs (module doc)."""
    done = [m for m in runs if "error" not in m]
    if not done:
        return {"runs": len(runs), "error": runs[0]["error"] if runs else "not run"}
    fol = [f for m in done for f in _followers(m)]
    periods = [f["update_period_worst"] for f in fol]
    return {
        "runs": len(runs), "done": len(done),
        **{k: max(f[k] for f in fol) for k in TARGETS},
        "eps_rms_median": float(np.median([max(f["eps_rms"] for f in _followers(m))
                                           for m in done])),
        "period_mean": float(np.mean(periods)), "period_worst": max(periods),
        "approach": min(m["closest_approach_min"] for m in done),
        "passed": sum(bool(m["passed"]) for m in done),
        "targets": sum(met_targets(m) for m in done),
    }


def grid(runs: dict[str, list[dict]]) -> dict[tuple[str, int], dict]:
    """The K x scheme cells."""
    out = {}
    for s in SCHEMES:
        for i, k in enumerate(KS):
            name, over = GROUPS[s][i], TDMA if s == "tdma" else None
            found = runs.get(f"{name}+tdma" if over else name, [])
            why = None if found else refusal(name, over)
            out[s, k] = {"runs": 0, "error": why} if why else cell(found)
    return out


def _row(label: str, c: dict) -> str:
    if "error" in c:
        return f"| {label} | {c['runs']} | {c['error']} |||||||||"
    return (f"| {label} | {c['done']} | {c['eps_rms_median']:.3f} / {c['eps_rms']:.3f} | "
            f"{c['delta_p95']:.3f} | "
            f"{c['eps_max']:.2f} | {c['delta_max']:.2f} | {c['period_mean']:.2f} / "
            f"{c['period_worst']:.2f} | {c['approach']:.2f} | {c['passed']} | "
            f"{c['targets']} |")


HEADER = ("| {} | runs | eps_rms median / worst run | delta_p95 | max \\|eps\\| | "
          "max \\|delta\\| | update period mean / worst [s] | closest approach [m] | "
          "passed criteria | met targets |\n|---|---|---|---|---|---|---|---|---|---|")


def tables(runs: dict[str, list[dict]]) -> str:
    cells = grid(runs)
    out = [HEADER.format("scheme, K")]
    out += [_row(f"{s}, K = {k}", cells[s, k]) for s in SCHEMES for k in KS]
    out += ["", HEADER.format("owtt, K = 4, clock")]
    out += [_row(f"{ppm:g} ppm", cell(runs.get(name, []))) for name, ppm in DRIFT.items()]
    return "\n".join(out)


def figure(runs: dict[str, list[dict]], path: Path) -> None:
    """Four panels: the worst follower's eps_rms and delta_p95, the update period, the
    closest approach against K (a line per scheme), and owtt at K = 4 against the drift."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = grid(runs)
    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    for s, mark, color in zip(SCHEMES, "osd", ("C0", "C1", "C2"), strict=True):
        ks = [k for k in KS if "error" not in cells[s, k]]
        val = {key: [cells[s, k][key] for k in ks]
               for key in ("eps_rms", "delta_p95", "period_mean", "approach")}
        ax[0, 0].plot(ks, val["eps_rms"], f"-{mark}", color=color, label=f"{s} eps_rms")
        ax[0, 0].plot(ks, val["delta_p95"], f"--{mark}", color=color,
                      label=f"{s} delta_p95")
        ax[0, 1].plot(ks, val["period_mean"], f"-{mark}", color=color, label=s)
        ax[1, 0].plot(ks, val["approach"], f"-{mark}", color=color, label=s)
        for k in KS:
            if cells[s, k].get("error", "").startswith("refused"):
                ax[1, 0].annotate(f"{s} K={k}: refused", (k, MIN_APPROACH), fontsize=7)
    ax[0, 0].axhline(TARGETS["eps_rms"], color="grey", lw=0.8, ls=":")
    ax[0, 0].axhline(TARGETS["delta_p95"], color="grey", lw=0.8, ls=":")
    ax[0, 0].set(yscale="log", ylabel="worst follower, worst run [m]",
                 title="formation errors (targets dotted)")
    ax[0, 1].set(ylim=(0, None), ylabel="[s]",
                 title="update period per follower (mean over runs)")
    ax[1, 0].axhline(MIN_APPROACH, color="grey", lw=0.8, ls=":")
    ax[1, 0].set(ylabel="[m]", title="closest approach of any pair (least over runs)")
    drift = [(ppm, cell(runs.get(n, []))) for n, ppm in DRIFT.items()]
    drift = [(p, c) for p, c in drift if "error" not in c]
    for key in ("eps_rms", "delta_p95", "eps_max", "delta_max"):
        ax[1, 1].plot([p for p, _ in drift], [c[key] for _, c in drift], "-o", label=key)
    ax[1, 1].set(xscale="log", xlabel="follower clock drift [ppm]", ylabel="[m]",
                 title="owtt, K = 4: worst follower, worst run")
    for a in ax.flat[:3]:
        a.set(xlabel="followers K", xticks=KS)
    for a in ax.flat:
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(f"Issue 19: K x scheme campaign ({sum(map(len, runs.values()))} runs)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="campaign folder (resumed)")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--group", action="append", choices=list(GROUPS), default=None)
    ap.add_argument("--report", action="store_true", help="no runs: the table and figure "
                    "of what DIR holds")
    ap.add_argument("--figure", type=Path, default=FIGURE)
    a = ap.parse_args()
    if not a.report:
        run_groups(a.out, a.group or list(GROUPS), a.seeds, a.workers)
    runs = load_runs(a.out)
    print(tables(runs))
    figure(runs, a.figure)
    print(f"\nfigure: {a.figure}; runs: {sum(map(len, runs.values()))}", file=sys.stderr)
    return 0 if runs else 1


if __name__ == "__main__":
    raise SystemExit(main())
