"""The ground station's cost: CPU time / wall time of ``medusa-monitor`` following the three
vehicles of a real-time SITL run, then replaying that run's ``.tlog`` at real time.

    python benchmarks/monitor_cost.py [--duration 150] [--warmup 15]

Runs ``medusa-sitl run --realtime`` on a straight-leg mission of ``--duration`` simulated
seconds with ``medusa-monitor`` attached to its GCS port in a tmux terminal (200 x 50, as an
operator would have it), and samples the monitor process's CPU time (utime + stime, /proc)
from ``--warmup`` s after the vehicles appear until the run ends; then plays the recorded
``.tlog`` with ``medusa-monitor replay --speed 1`` for the same wall time. Target (issue 10):
under 5 % of a core. Prints a table (machine noted).
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from conftest import VEHICLES, free_port_base, free_udp_port, medusa_sitl_argv  # noqa: E402
from sitl_realtime import MISSION, cpu_seconds  # noqa: E402  (its one-leg run, /proc CPU)
from test_monitor_tmux import Tmux, three_vehicles  # noqa: E402  (the tests' tmux driver)

from medusa_onboard.links.tlog import read_tlog  # noqa: E402
from medusa_onboard.monitor.app import VIEW_PERIOD  # noqa: E402

MONITOR = [sys.executable, "-m", "medusa_onboard.monitor.cli"]
TARGET = 0.05  # of one core


def monitor_pid(tmux: Tmux, timeout: float = 20.0) -> int:
    """The monitor's Python process: the child of the pane's shell."""
    deadline = time.monotonic() + timeout
    pane = int(tmux._tmux("display", "-p", "-t", "t", "#{pane_pid}").strip())
    while time.monotonic() < deadline:
        kids = subprocess.run(["pgrep", "-P", str(pane)], capture_output=True, text=True)
        if kids.stdout.split():
            return int(kids.stdout.split()[0])
        time.sleep(0.2)
    raise RuntimeError("the monitor process did not start")


def measure(tmux: Tmux, seconds: float, warmup: float) -> tuple[float, float]:
    """(wall, cpu) seconds of the monitor over ``seconds`` after ``warmup``."""
    tmux.wait_for("the three vehicles", three_vehicles, timeout=60)
    pid = monitor_pid(tmux)
    time.sleep(warmup)
    c0, w0 = cpu_seconds(pid), time.monotonic()
    time.sleep(seconds)
    return time.monotonic() - w0, cpu_seconds(pid) - c0


def frames_per_second(tlog: Path) -> float:
    stamps = [t for t, _ in read_tlog(tlog)]
    return (len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-6)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=150.0, help="simulated s (real time)")
    p.add_argument("--warmup", type=float, default=15.0)
    args = p.parse_args()
    if shutil.which("tmux") is None:
        print("tmux is needed (apt-get install tmux)", file=sys.stderr)
        return 2
    work = Path(tempfile.mkdtemp(prefix="monitor_bench_"))
    mission = work / "mission.toml"
    base = ROOT / "configs/missions/paper_lawnmower_improved.toml"
    mission.write_text(MISSION.format(base=base.as_posix(), duration=args.duration,
                                      length=0.5 * args.duration))
    port = free_udp_port()
    tlog = work / "monitor.tlog"
    tmux = Tmux([*MONITOR, f"udpin:127.0.0.1:{port}", "--tlog", str(tlog)], work)
    run = subprocess.Popen([*medusa_sitl_argv(), "run", str(mission), "--out", str(work / "run"),
                            "--port-base", str(free_port_base()), "--gcs-port", str(port),
                            "--vehicles", str(VEHICLES), "--realtime", "--quiet",
                            "--no-figures"], stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    rows = []
    try:
        window = args.duration - args.warmup - 40.0  # the vehicles start ~5 s in, end early
        wall, cpu = measure(tmux, window, args.warmup)
        run.wait(timeout=args.duration + 120)
        tmux.keys("q")
        time.sleep(2)
        fps = frames_per_second(tlog)
        rows.append(("live SITL run (--realtime), udpin", wall, cpu, fps))
    finally:
        tmux.kill()
        if run.poll() is None:
            run.terminate()
            run.wait(30)
    replay = Tmux([*MONITOR, "replay", str(tlog), "--speed", "1"], work)
    try:
        wall, cpu = measure(replay, window, args.warmup)
        rows.append(("replay of its .tlog, --speed 1", wall, cpu, fps))
    finally:
        replay.kill()
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; monitor in tmux 200x50, view redrawn every "
          f"{VIEW_PERIOD} s")
    print("| source | wall [s] | CPU [s] | CPU / wall | frames/s received | target < 5 % |")
    print("|---|---|---|---|---|---|")
    for name, wall, cpu, fps in rows:
        ok = "met" if cpu / wall < TARGET else "MISSED"
        print(f"| {name} | {wall:.0f} | {cpu:.2f} | {100 * cpu / wall:.1f} % | {fps:.0f} | {ok} |")
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
