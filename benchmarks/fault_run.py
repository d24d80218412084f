"""Fault scenarios in the multi-process SITL: what ``medusa-sitl run`` does when its processes fail.

    python benchmarks/fault_run.py [--scenarios NAME ...] [--keep DIR]

Runs each scenario mission of ``configs/missions/`` (``fault_*.toml``; first the improved
paper mission without faults, the reference) with ``medusa-sitl run`` in lockstep, each on
a free port block, and prints one table row per scenario:

- outcome: the exit code and, for a run ended early, the orchestrator's message (it names
  the process);
- time to name / stop [s wall], from ``faults.json``: from the fault to the failure being
  named (the configured timeout plus the detection delay), then from there to every child
  gone; for a kill, how long the restarted daemon took to answer; for a brief stall, how
  long the run stood still;
- max abs(eps), abs(delta) [m] from ground truth from the restart + 90 s to the end (the
  kill; the target is 2 m);
- truth: continuous (every 0.1 s frame present, read back with numpy from the ``truth.csv``
  written as the run went) and, for the brief stall, byte-identical to the reference's;
- safety (a leader killed for good, issue 16): the follower's closest approach to each
  leader from the kill on [m, truth; target >= max(0.4 d, 4 m) = 5.2 m], when the other
  leader paused [s after the kill; target <= 60 s] and the follower's largest speed over
  the last 60 s (it holds);
- safety of a leader's clock step (``--scenarios fault_clock_jump_back``, issue 16): max
  of abs(eps), abs(delta) [m, truth] over the 60 s after the step (target 3 m) and from 60 s
  after it to the end (target 2 m), and the steps the leader's daemon logged (its HIL
  link's ``clock_step`` events / its core's "vehicle clock stepped" mode rows; 1 / 1);
- left: processes of the run still alive (found by the port base on their command line,
  and every pid ``faults.json`` records) and ports of its block that cannot be bound again.

Targets: the follower back within 2 m of the formation 90 s after its restart, truth and
logs complete; a leader killed for good: the follower never closer than 5.2 m to a vehicle,
the other leader paused within 60 s, the follower holding; a frozen world or a stalled
daemon named and everything stopped within 10 s (or the run resumed when the stall was
brief); no process or port left behind.
"""

from __future__ import annotations

import argparse
import json
import platform
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from conftest import free_port_base, free_udp_port, medusa_sitl_argv  # noqa: E402

from sitl.mission import load_mission  # noqa: E402
from sitl.multiprocess.tables import read_modes, read_table  # noqa: E402
from sitl.results.metrics import true_errors  # noqa: E402
from sitl.world import TRUTH_COLUMNS  # noqa: E402

MISSIONS = ROOT / "configs" / "missions"
REFERENCE = "paper_lawnmower_improved"
SCENARIOS = ("fault_follower_kill", "fault_leader_kill", "fault_stall_brief",
             "fault_stall_long", "fault_world_freeze")
REJOIN_AFTER = 90.0  # [s] after the restart
D = 13.0  # formation side of the paper mission [m]
STEP_WINDOW = 60.0  # [s] after a clock step: within 3 m during, 2 m after


def processes_of(base: int) -> list[int]:
    """Live (not zombie) processes whose command line has ``--port-base B``."""
    needle = f"--port-base\0{base}\0".encode()
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if needle in (d / "cmdline").read_bytes() and _state(int(d.name)) not in (
                        None, "Z"):
                    out.append(int(d.name))
            except OSError:
                pass
    return out


def _state(pid: int) -> str | None:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text[text.rindex(")") + 2:].split(" ", 1)[0]


def ports_taken(base: int) -> list[int]:
    taken = []
    for port in [base + 2, base + 3] + [base + 10 * i + k for i in (1, 2, 3) for k in (0, 1, 3)]:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            taken.append(port)
        finally:
            s.close()
    return taken


def run(name: str, out: Path) -> dict:
    base = free_port_base()
    t0 = time.monotonic()
    p = subprocess.run([*medusa_sitl_argv(), "run", str(MISSIONS / f"{name}.toml"), "--out",
                        str(out), "--port-base", str(base), "--gcs-port", str(free_udp_port()),
                        "--quiet", "--no-figures"], capture_output=True, text=True)
    wall = time.monotonic() - t0
    faults = json.loads((out / "faults.json").read_text())
    pids = [e["pid"] for e in faults["events"] if "pid" in e]
    left = sorted(set(processes_of(base)) | {p for p in pids if _state(p) not in (None, "Z")})
    return {"name": name, "code": p.returncode, "stderr": p.stderr, "stdout": p.stdout,
            "wall": wall, "faults": faults, "left": left, "ports": ports_taken(base),
            "out": out}


def _ev(r: dict, what: str) -> dict | None:
    return next((e for e in r["faults"]["events"] if e["what"] == what), None)


def outcome(r: dict) -> str:
    f = r["faults"]["failure"]
    if f is None:
        verdict = "PASS" if r["code"] == 0 else "FAIL (criteria)"
        return f"completed, exit {r['code']} {verdict}"
    return f"exit {r['code']}: {f.split(' (see ')[0]}"


def timing(r: dict) -> str:
    failure, stopped = _ev(r, "failure"), _ev(r, "stopped")
    if failure is not None:
        start = _ev(r, "stall") or _ev(r, "world_freeze")
        named = failure["wall"] - start["wall"] if start else float("nan")
        return f"named {named:.1f}, stopped +{stopped['wall'] - failure['wall']:.1f}"
    up = _ev(r, "answered after restart")
    if up is not None:
        return f"restarted daemon answered {up['wall_after_restart']:.1f}"
    stall, cont = _ev(r, "stall"), _ev(r, "continue")
    if stall is not None and cont is not None:
        return f"stood still {cont['wall'] - stall['wall']:.1f}, resumed"
    return "-"


def truth_of(out: Path) -> np.ndarray:
    return np.genfromtxt(out / "truth.csv", delimiter=",", names=True)


def rejoin(r: dict) -> str:
    restart = _ev(r, "restart")
    if restart is None:
        return "-"
    tr = truth_of(r["out"])
    z2 = np.hypot(tr["x2"] - tr["x1"], tr["y2"] - tr["y1"])
    z3 = np.hypot(tr["x3"] - tr["x1"], tr["y3"] - tr["y1"])
    after = tr["t"] >= restart["t"] + REJOIN_AFTER
    eps, delta = 0.5 * (z2 + z3)[after] - D, (z3 - z2)[after]
    return f"{np.abs(eps).max():.2f}, {np.abs(delta).max():.2f}"


def safety(r: dict) -> str:
    """Closest approaches, the other leader's pause and the follower's hold after a
    leader's kill for good (module docstring); "-" for the other scenarios."""
    kill = _ev(r, "kill")
    if kill is None:
        return clock_step_safety(r)
    if _ev(r, "restart") is not None:
        return "-"
    tr = truth_of(r["out"])
    after = tr["t"] >= kill["t"]
    z2 = np.hypot(tr["x2"] - tr["x1"], tr["y2"] - tr["y1"])[after]
    z3 = np.hypot(tr["x3"] - tr["x1"], tr["y3"] - tr["y1"])[after]
    target = 5 - int(kill["sysid"])  # the other leader: 3 for 2, 2 for 3
    paused = [t for t, sysid, mode, _ in read_modes(r["out"] / "modes.csv")
              if sysid == target and mode == "paused" and t >= kill["t"]]
    pause = f"{paused[0] - kill['t']:.1f}" if paused else "never"
    last = tr["t"] >= tr["t"][-1] - 60.0
    return (f"closest {z2.min():.2f} / {z3.min():.2f} m, leader {target} paused +{pause} s, "
            f"follower |u| <= {np.abs(tr['u1'][last]).max():.2f} m/s last 60 s")


def clock_step_safety(r: dict) -> str:
    """Formation error during and after a ``clock_jump``, and the steps its target logged
    (module docstring); "-" without one."""
    jumps = [f for f in load_mission(r["out"] / "mission.toml").mission.faults
             if f.kind == "clock_jump"]
    if not jumps:
        return "-"
    f = jumps[0]
    tr = read_table(r["out"] / "truth.csv", TRUTH_COLUMNS)
    eps, delta = true_errors(tr, D)
    worst = np.maximum(np.abs(eps), np.abs(delta))
    during = (tr["t"] >= f.start) & (tr["t"] < f.start + STEP_WINDOW)
    after = tr["t"] >= f.start + STEP_WINDOW
    log = r["out"] / "logs" / f"leader{f.target}.log"
    hil = sum('"event": "clock_step"' in line for line in log.read_text().splitlines())
    core = sum(1 for _, sysid, _, why in read_modes(r["out"] / "modes.csv")
               if sysid == f.target and why.startswith("vehicle clock stepped"))
    def peak(sel: np.ndarray) -> str:  # a run that stopped early has no "after"
        return f"{worst[sel].max():.2f}" if sel.any() else "none"

    return (f"clock {f.clock_offset:+.0f} s on {f.target}: max(abs(eps), abs(delta)) "
            f"{peak(during)} m first {STEP_WINDOW:.0f} s, {peak(after)} m after; "
            f"logged {hil} / {core}")


def truth_note(r: dict, reference: Path | None) -> str:
    tr = truth_of(r["out"])
    continuous = bool(np.allclose(np.diff(tr["t"]), 0.1, atol=1e-6))
    note = f"{'continuous' if continuous else 'GAPS'} to {tr['t'][-1]:.1f} s"
    if r["name"] == "fault_stall_brief" and reference is not None:
        same = (r["out"] / "truth.csv").read_bytes() == (reference / "truth.csv").read_bytes()
        note += ", = reference" if same else ", differs from reference"
    if r["name"] == "fault_follower_kill":
        logs = r["out"] / "logs" / "follower.log"
        starts = sum('"event": "start"' in line for line in logs.read_text().splitlines())
        note += f", follower.log: {starts} starts"
    return note


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--keep", default=None, help="keep the run folders here")
    args = ap.parse_args()
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="fault_run_"))
    print(f"# machine: {platform.machine()}, {__import__('os').cpu_count()} cores, "
          f"Python {platform.python_version()}; lockstep, [sitl] defaults (timeouts 10 s)")
    print("| scenario | outcome | time to name / stop [s wall] | max abs(eps), abs(delta) "
          "from restart + 90 s [m] | safety | truth | processes / ports left | run [s wall] |")
    print("|---|---|---|---|---|---|---|---|")
    reference = None
    for name in [REFERENCE, *args.scenarios]:
        r = run(name, root / name)
        if name == REFERENCE:
            reference = r["out"]
        left = f"{len(r['left'])} / {len(r['ports'])}"
        print(f"| {name} | {outcome(r)} | {timing(r)} | {rejoin(r)} | {safety(r)} | "
              f"{truth_note(r, reference)} | {left} | {r['wall']:.0f} |", flush=True)
    print(f"# run folders in {root}")


if __name__ == "__main__":
    main()
