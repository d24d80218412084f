"""The web ground station's fleet screenshot for the docs, taken by hand:
``docs/figures/web_monitor_fleet.png``.

    python benchmarks/web_screenshot.py [--at 90] [--out docs/figures/web_monitor_fleet.png]

Runs ``medusa-sitl run configs/missions/fleet_tdma_k2.toml --web --speed 5`` (two
followers behind the two leaders, the paper's TDMA; real processes, loopback), opens the
page in headless Chromium (Playwright, /usr/bin/chromium) and, once the page's state is
``--at`` s of simulated time into the run (``--at`` / 5 s of wall after the four vehicles
appeared) with both followers' ellipses and measured
ranges on it, chooses the chart's "fit: the fleet" (the formation close up, not its whole
track) and writes the page's screenshot (1400 x 820 CSS px: the chart, the tables and the
plots side by side, legible at the README's width). Prints what the picture shows.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from conftest import (  # noqa: E402
    VEHICLES,
    free_port_base,
    free_udp_port,
    medusa_sitl_argv,
    stop_process_group,  # noqa: E402
)
from test_web_browser import BROWSER_ARGS, CHROMIUM, free_tcp_port, wait_serving  # noqa: E402

MISSION = ROOT / "configs/missions/fleet_tdma_k2.toml"
FIGURE = ROOT / "docs/figures/web_monitor_fleet.png"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--at", type=float, default=90.0, help="simulated s into the run")
    p.add_argument("--out", type=Path, default=FIGURE)
    args = p.parse_args()
    from playwright.sync_api import sync_playwright

    work = Path(tempfile.mkdtemp(prefix="web_shot_"))
    port = free_tcp_port()
    run = subprocess.Popen([*medusa_sitl_argv(), "run", str(MISSION), "--out", str(work / "run"),
                            "--port-base", str(free_port_base()), "--gcs-port",
                            str(free_udp_port()), "--vehicles", str(VEHICLES), "--speed", "5",
                            "--quiet", "--no-figures", "--web", "--web-port", str(port)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           start_new_session=True)
    url = f"http://127.0.0.1:{port}/"
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=BROWSER_ARGS)
            page = browser.new_page(viewport={"width": 1400, "height": 820})
            wait_serving(url, run, work, timeout=60)
            page.goto(url)
            page.wait_for_function(
                "(s => s && s.vehicles.length === 4 && s.vehicles.filter(v => v.x !== null)"
                ".length === 4)(window.medusa.state)", timeout=120_000)
            t_first = page.evaluate("medusa.state.t")  # [s, wall]: the run's start, about
            page.wait_for_function(
                f"(s => s.t - {t_first} >= {args.at / 5.0} && s.formations.length === 2 && "
                "s.formations.every(f => f.ellipse && f.measured.length > 0))"
                "(window.medusa.state)", timeout=int(args.at / 5 * 1000 + 120_000))
            page.select_option("#fit", "fleet")  # the formation close up
            page.wait_for_timeout(400)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(args.out))
            st = page.evaluate("medusa.state")
            drawn = page.evaluate("medusa.drawn")
            browser.close()
    finally:
        stop_process_group(run)
    print(f"{args.out}: {args.out.stat().st_size / 1024:.0f} kB, state t = {st['t']:.1f}")
    for f in st["formations"]:
        e = f["ellipse"]
        print(f"  follower {f['follower']}: ellipse {e['a']:.2f} x {e['b']:.2f} m (1 sigma), "
              f"measured {[(m['leader'], m['range'], m['age']) for m in f['measured']]}, "
              f"estimated {[(r['leader'], r['range']) for r in f['ranges']]}")
    print(f"  drawn: {len(drawn['ellipses'])} ellipses, {drawn['measured']} measured ranges")
    return 0


if __name__ == "__main__":
    sys.exit(main())
