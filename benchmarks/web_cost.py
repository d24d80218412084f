"""The browser ground station's cost: CPU of ``medusa-monitor web`` at 3 vehicles with one
page at 10 Hz, and its memory (server RSS, the page's JS heap) over a long run.

    python benchmarks/web_cost.py [--duration 150] [--warmup 15] [--hours 3] [--speed 30]

1. CPU: ``medusa-sitl run --realtime`` of the straight-leg mission of
   ``benchmarks/sitl_realtime.py`` (``--duration`` simulated s) with ``medusa-monitor web``
   on its GCS port and one headless Chromium page (Playwright, /usr/bin/chromium) connected,
   taking the 10 Hz state messages; the server's CPU time (utime + stime, /proc) over
   ``--duration - warmup - 40`` s (>= 60 s by default) from ``--warmup`` s after the three
   vehicles appear. Target (issue 20): <= 5 % of a core.
2. Memory: a synthetic ``--hours`` h .tlog of the three vehicles (``tests/test_monitor_io``'s
   run: 2 Hz telemetry, moving 0.5 m/s east) played by ``medusa-monitor web --replay
   --speed X`` with the page connected; every 30 s of wall: the log time reached, the
   server's RSS (/proc VmRSS), the page's JS heap (DevTools Runtime.getHeapUsage, after a
   GC), the track points held in the server and in the page, the states the page drew per
   second and how long a round trip into the page took (responsive or not).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from conftest import VEHICLES, free_port_base, free_udp_port, medusa_sitl_argv  # noqa: E402
from sitl_realtime import MISSION, cpu_seconds  # noqa: E402  (its one-leg run, /proc CPU)
from test_monitor_io import _write_run  # noqa: E402  (the tests' synthetic run)
from test_web_browser import BROWSER_ARGS, CHROMIUM, start_web, stop  # noqa: E402

from medusa_onboard.monitor.web.server import UPDATE_PERIOD  # noqa: E402

TARGET = 0.05  # of one core


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def wait_three(page, timeout: float = 90.0) -> None:
    page.wait_for_function("window.medusa.state && window.medusa.state.vehicles.filter("
                           "v => v.x !== null).length === 3", timeout=timeout * 1000)


def cpu_live(browser, work: Path, duration: float, warmup: float) -> tuple[float, float, float]:
    """(wall, cpu [s], states/s the page drew) of the server on a real-time SITL run."""
    mission = work / "mission.toml"
    base = ROOT / "configs/missions/paper_lawnmower_improved.toml"
    mission.write_text(MISSION.format(base=base.as_posix(), duration=duration,
                                      length=0.5 * duration))
    port = free_udp_port()
    web, url = start_web([f"udpin:127.0.0.1:{port}", "--no-tlog"], work)
    run = subprocess.Popen([*medusa_sitl_argv(), "run", str(mission), "--out", str(work / "run"),
                            "--port-base", str(free_port_base()), "--gcs-port", str(port),
                            "--vehicles", str(VEHICLES), "--realtime", "--quiet",
                            "--no-figures"], stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    page = browser.new_page(viewport={"width": 1760, "height": 900})
    try:
        page.goto(url)
        wait_three(page)
        time.sleep(warmup)
        window = duration - warmup - 40.0
        c0, w0, s0 = cpu_seconds(web.pid), time.monotonic(), page.evaluate("medusa.states")
        time.sleep(window)
        wall = time.monotonic() - w0
        cpu = cpu_seconds(web.pid) - c0
        states = (page.evaluate("medusa.states") - s0) / wall
        run.wait(timeout=duration + 120)
        return wall, cpu, states
    finally:
        page.close()
        stop(web)
        if run.poll() is None:
            run.terminate()
            run.wait(30)


def memory_replay(browser, work: Path, hours: float, speed: float) -> list[tuple]:
    tlog = work / "long.tlog"
    _write_run(tlog, int(hours * 3600))
    web, url = start_web(["--replay", str(tlog), "--speed", str(speed)], work)
    page = browser.new_page(viewport={"width": 1760, "height": 900})
    cdp = page.context.new_cdp_session(page)
    rows = []
    try:
        page.goto(url)
        wait_three(page)
        w0 = time.monotonic()
        while True:
            time.sleep(30.0)
            cdp.send("HeapProfiler.collectGarbage")
            heap = cdp.send("Runtime.getHeapUsage")["usedSize"] / 2**20
            s0, t0 = page.evaluate("medusa.states"), time.monotonic()
            page.evaluate("1")
            rtt = time.monotonic() - t0
            time.sleep(2.0)
            drawn = (page.evaluate("medusa.states") - s0) / (time.monotonic() - t0)
            r = page.evaluate("medusa.state.replay")
            server_pts = page.evaluate("medusa.state.stats.track_points")
            page_pts = page.evaluate("Object.values(medusa.tracks).reduce((n, t) => "
                                     "n + t.length, 0)")
            rows.append((time.monotonic() - w0, (r["t"] - r["t0"]) / 3600, rss_mb(web.pid),
                         heap, server_pts, page_pts, drawn, rtt * 1000))
            if r["t"] >= r["t_end"]:
                return rows
    finally:
        page.close()
        stop(web)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=150.0, help="simulated s (real time)")
    p.add_argument("--warmup", type=float, default=15.0)
    p.add_argument("--hours", type=float, default=3.0, help="length of the synthetic log")
    p.add_argument("--speed", type=float, default=30.0, help="its replay pace")
    args = p.parse_args()
    from playwright.sync_api import sync_playwright

    work = Path(tempfile.mkdtemp(prefix="web_bench_"))
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=BROWSER_ARGS)
        wall, cpu, states = cpu_live(browser, work, args.duration, args.warmup)
        rows = memory_replay(browser, work, args.hours, args.speed)
        browser.close()
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; one headless Chromium page, state every "
          f"{UPDATE_PERIOD} s")
    print("| source | wall [s] | server CPU [s] | CPU / wall | states/s drawn | target <= 5 % |")
    print("|---|---|---|---|---|---|")
    ok = "met" if cpu / wall <= TARGET else "MISSED"
    print(f"| live SITL run (--realtime), 3 vehicles | {wall:.0f} | {cpu:.2f} | "
          f"{100 * cpu / wall:.1f} % | {states:.1f} | {ok} |")
    print()
    print(f"# {args.hours:g} h synthetic log (3 vehicles, 2 Hz), --replay --speed {args.speed:g}")
    print("| wall [s] | log [h] | server RSS [MB] | page JS heap [MB] | track points server "
          "| track points page | states/s drawn | page round trip [ms] |")
    print("|---|---|---|---|---|---|---|---|")
    for w, h, rss, heap, sp, pp, drawn, rtt in rows:
        print(f"| {w:.0f} | {h:.2f} | {rss:.0f} | {heap:.1f} | {sp} | {pp} | {drawn:.1f} | "
              f"{rtt:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
