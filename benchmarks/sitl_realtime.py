"""Real-time SITL: per-daemon control-loop period jitter, CPU and memory.

    python benchmarks/sitl_realtime.py [--duration 120] [--baseline ../wt-base]

Runs ``medusa-sitl run --realtime`` on a straight-leg mission of ``--duration`` simulated
seconds (paced to the wall clock), samples each daemon's CPU time and resident memory from
/proc while it runs, and reads the world's record of when each daemon's answer (its
thruster command) arrived: the control-loop period jitter is the deviation of those
intervals from the 100 ms frame period (world pacing and daemon work together). Side by
side, in the same run, a bare Python loop that only sleeps to a 100 ms grid measures the
machine's own floor (a virtual machine's vCPUs can be descheduled by its host).
``--baseline DIR``: the same run from another checkout (a worktree of main; its modules
first on the path) at the same time, on its own ports, and its rows beside this one's.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from conftest import free_port_base, free_udp_port  # noqa: E402  (free ports, as the tests)

MISSION = """
extends = "{base}"
name = "realtime_bench"
duration = {duration}
settle_time = 30.0
[path.lawnmower]
start = [0.0, 0.0]
heading_deg = 90.0
leg_length = {length}
spacing = 40.0
legs = 1
[criteria]
require_converged = false
"""
TICK = os.sysconf("SC_CLK_TCK")


def daemons(base: int) -> dict[str, int]:
    out = {}
    for name in ("follower", "leader2", "leader3"):
        p = subprocess.run(["pgrep", "-f", f"medusa_onboard.daemon --config .*{name}.toml.*"
                            f"--port-base {base}"], capture_output=True, text=True)
        if p.stdout.split():
            out[name] = int(p.stdout.split()[0])
    return out


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK  # utime + stime


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


BARE_LOOP = """
import time, json, sys
t0 = time.perf_counter(); late = []
for k in range(1, int(float(sys.argv[1]) * 10)):
    target = t0 + k * 0.1
    d = target - time.perf_counter()
    if d > 0:
        time.sleep(d)
    late.append(time.perf_counter() - target)
print(json.dumps(late))
"""


def start(root: Path, d: Path, duration: float, port_base: int, gcs_port: int
          ) -> subprocess.Popen:
    """``medusa-sitl run --realtime`` of the straight-leg mission from checkout ``root``,
    its files in ``d``."""
    mission = d / "m.toml"
    base = (root / "configs" / "missions" / "paper_lawnmower_improved.toml").as_posix()
    mission.write_text(MISSION.format(base=base, duration=duration, length=0.5 * duration))
    return subprocess.Popen([sys.executable, "-m", "sitl.cli", "run", str(mission),
                             "--out", str(d / "out"), "--realtime", "--port-base",
                             str(port_base), "--gcs-port", str(gcs_port),
                             "--no-figures", "--quiet"], cwd=root,
                            env=dict(os.environ, PYTHONPATH=str(root)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--port-base", type=int, default=None,
                    help="base port of the SITL run (default: a free block)")
    ap.add_argument("--gcs-port", type=int, default=None,
                    help="the daemons' GCS telemetry port (default: a free one)")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="another checkout run at the same time (e.g. a worktree of main)")
    a = ap.parse_args()
    trees = {"this": ROOT} if a.baseline is None else {"this": ROOT,
                                                       "baseline": a.baseline.resolve()}
    bases = {"this": a.port_base or free_port_base()}
    if a.baseline is not None:
        bases["baseline"] = free_port_base()
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; {a.duration:.0f} s paced to the wall clock")
    with tempfile.TemporaryDirectory() as tmp:
        dirs = {k: Path(tmp) / k for k in trees}
        procs = {}
        for k, root in trees.items():
            dirs[k].mkdir()
            gcs = a.gcs_port if (k == "this" and a.gcs_port) else free_udp_port()
            procs[k] = start(root, dirs[k], a.duration, bases[k], gcs)
        bare = subprocess.Popen([sys.executable, "-c", BARE_LOOP, str(a.duration - 20.0)],
                                stdout=subprocess.PIPE, text=True)
        pids: dict[str, dict[str, int]] = {k: {} for k in trees}
        while any(len(pids[k]) < 3 and procs[k].poll() is None for k in trees):
            time.sleep(0.5)
            pids = {k: daemons(bases[k]) for k in trees}
        time.sleep(10.0)  # past start-up
        t0, c0 = time.monotonic(), {k: {n: cpu_seconds(p) for n, p in pids[k].items()}
                                    for k in trees}
        time.sleep(max(5.0, a.duration - 25.0))
        t1, c1 = time.monotonic(), {k: {n: cpu_seconds(p) for n, p in pids[k].items()}
                                    for k in trees}
        mem = {k: {n: rss_mb(p) for n, p in pids[k].items()} for k in trees}
        for k in trees:
            out, err = procs[k].communicate(timeout=120)
            if procs[k].returncode not in (0, 1):
                sys.exit(f"{k}: run failed ({procs[k].returncode}):\n{out}{err}")
        late = sorted(abs(x) * 1e3 for x in json.loads(bare.communicate(timeout=60)[0]))
        worlds = {k: json.loads((dirs[k] / "out" / "world.json").read_text()) for k in trees}
    print("| checkout | daemon | period jitter p50 [ms] | p99 [ms] | max [ms] | "
          "CPU [% of a core] | peak RSS [MB] |")
    print("|---|---|---|---|---|---|---|")
    for k in trees:
        for sysid, name in ((1, "follower"), (2, "leader2"), (3, "leader3")):
            j = worlds[k]["answer_period"][str(sysid)]
            cpu = 100.0 * (c1[k][name] - c0[k][name]) / (t1 - t0)
            print(f"| {k} | {name} | {j['jitter_p50_ms']:.2f} | {j['jitter_p99_ms']:.2f} | "
                  f"{j['jitter_max_ms']:.2f} | {cpu:.1f} | {mem[k][name]:.0f} |")
    print(f"| - | bare sleep loop (machine floor) | {late[len(late) // 2]:.2f} | "
          f"{late[int(0.99 * (len(late) - 1))]:.2f} | {late[-1]:.2f} | - | - |")
    print("# targets: jitter p99 <= 5 ms at 10 Hz, CPU <= 5 % of a core, RSS <= 128 MB")


if __name__ == "__main__":
    main()
