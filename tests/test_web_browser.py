"""``medusa-monitor web`` in a real browser: Debian's headless Chromium driven by Playwright
(pointed at /usr/bin/chromium: nothing downloaded), on a live ``medusa-sitl run --web`` of
the short mission (real UDP on loopback, real processes), then on the .tlog the page's
server recorded. Every wait has a deadline.

With ``MEDUSA_UPDATE_SCREENSHOT=1`` the live page's screenshot is written to
docs/figures/web_monitor.png (the user doc's picture); otherwise to the test's folder.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import (
    VEHICLES,
    free_port_base,
    free_udp_port,
    medusa_sitl_argv,
    short_mission,
    stop_process_group,
)

CHROMIUM = Path("/usr/bin/chromium")
try:
    from playwright.sync_api import Page, sync_playwright
except ImportError:  # the web-test extra is not installed
    sync_playwright = None  # type: ignore[assignment]

pytestmark = [
    pytest.mark.skipif(sync_playwright is None,
                       reason="playwright is not installed (pip install -e '.[web-test]')"),
    pytest.mark.skipif(not CHROMIUM.exists(),
                       reason="/usr/bin/chromium is missing (apt-get install chromium; .ci/run "
                              "installs it)"),
]
BROWSER_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update",
                "--disable-sync"]
MONITOR = [sys.executable, "-m", "medusa_onboard.monitor.cli"]
FIGURE = Path(__file__).resolve().parents[1] / "docs" / "figures" / "web_monitor.png"


def free_tcp_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_serving(url: str, proc: subprocess.Popen, folder: Path, timeout: float = 30) -> None:
    """Until ``url`` answers HTTP; fails if ``proc`` ended or after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            urllib.request.urlopen(url + "state.json", timeout=2).read()
            return
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                err = folder / "web.err"
                pytest.fail(f"no page on {url}: {err.read_text() if err.exists() else ''}")
            time.sleep(0.2)


def start_web(args: list[str], folder: Path) -> tuple[subprocess.Popen, str]:
    """``medusa-monitor web ARGS --port P`` once it answers HTTP: (process, its URL)."""
    port = free_tcp_port()
    with open(folder / "web.err", "w") as err:  # the child keeps its own descriptor
        proc = subprocess.Popen([*MONITOR, "web", *args, "--port", str(port)], cwd=folder,
                                stdout=subprocess.DEVNULL, stderr=err)
    url = f"http://127.0.0.1:{port}/"
    try:
        wait_serving(url, proc, folder)
    except BaseException:
        stop(proc)
        raise
    return proc, url


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


@pytest.fixture(scope="module")
def browser() -> Iterator:
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=BROWSER_ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory, browser) -> Iterator[dict]:
    """``medusa-sitl run --web`` of the short mission at 2x real time (the page served on
    the run's GCS port with the run's keys, recording ``RUN/monitor.tlog``), a page open."""
    folder = tmp_path_factory.mktemp("web")
    (folder / "short.toml").write_text(short_mission("web"))
    out = folder / "run"
    port = free_tcp_port()
    run = subprocess.Popen([*medusa_sitl_argv(), "run", str(folder / "short.toml"), "--out",
                            str(out), "--port-base", str(free_port_base()), "--gcs-port",
                            str(free_udp_port()), "--vehicles", str(VEHICLES), "--speed", "2",
                            "--quiet", "--web", "--web-port", str(port)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           start_new_session=True)
    url = f"http://127.0.0.1:{port}/"
    page = browser.new_page(viewport={"width": 1760, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    try:
        wait_serving(url, run, folder)
        page.goto(url)
        yield {"page": page, "run": run, "out": out, "folder": folder, "errors": errors}
    finally:
        page.close()
        stop_process_group(run)


def positions(page: Page) -> dict[int, tuple[float, float]]:
    """{sysid: (north, east)} as the page's vehicle table shows them."""
    rows = page.eval_on_selector_all(
        "#vehicles tr[data-sysid]",
        "rows => rows.map(r => [...r.cells].slice(0, 6).map(c => c.textContent))")
    return {int(r[0]): (float(r[4]), float(r[5])) for r in rows if r[4] != "-"}


def mode_of(page: Page, sysid: int) -> str:
    return page.text_content(f'#vehicles tr[data-sysid="{sysid}"] td.mode') or ""


def test_the_page_shows_every_vehicle_moving(live: dict) -> None:
    page: Page = live["page"]
    page.wait_for_function("window.medusa.state && window.medusa.state.vehicles.filter("
                           "v => v.x !== null).length === 3", timeout=60_000)
    before = positions(page)
    map_before = page.eval_on_selector("#map", "c => c.toDataURL()")
    deadline = time.monotonic() + 30  # each has moved more than 1 m between two reads
    while True:
        page.wait_for_timeout(1000)
        after = positions(page)
        moved = {i: abs(after[i][0] - before[i][0]) + abs(after[i][1] - before[i][1])
                 for i in after}
        if sorted(after) == [1, 2, 3] and all(m > 1.0 for m in moved.values()):
            break
        assert time.monotonic() < deadline, f"not all moving: {before} -> {after}"
    assert page.eval_on_selector("#map", "c => c.toDataURL()") != map_before
    assert page.text_content("#cmdstate") == "commands signed"
    assert not live["errors"]


def test_the_page_draws_the_covariance_ellipse_and_the_measured_ranges(live: dict) -> None:
    """The follower sends its covariance and its measured ranges: the page's state has the
    ellipse's axes (a >= b > 0, from the covariance, not pos_sd's circle) and the canvas
    draws that ellipse (its radii in the map's scale, in a's ratio to b, turned by its
    angle) and a solid line per measured range, beside the dashed estimated ones."""
    page: Page = live["page"]
    page.wait_for_function("window.medusa.state && window.medusa.state.formations.some("
                           "f => f.ellipse && f.measured.length === 2)", timeout=60_000)
    page.wait_for_timeout(300)  # the next display frame drew it
    f = page.evaluate("medusa.state.formations.find(f => f.ellipse)")
    e = f["ellipse"]
    assert e["sigma"] == 1.0 and e["a"] >= e["b"] > 0.0
    assert e["a"] <= f["pos_sd"] * 1.01 + 0.01  # pos_sd is its worst axis (3 decimals each)
    drawn = page.evaluate("medusa.drawn")
    assert drawn["circles"] == 0 and drawn["measured"] >= 2
    (el,) = [d for d in drawn["ellipses"] if d["follower"] == f["follower"]]
    assert el["rx"] / el["ry"] == pytest.approx(e["a"] / e["b"], rel=0.05)
    assert el["rotation"] == pytest.approx(e["angle"] - math.pi / 2, abs=0.05)
    assert {m["leader"] for m in f["measured"]} == {r["leader"] for r in f["ranges"]}
    for m in f["measured"]:
        assert 0.0 <= m["age"] <= m["max_age"] and m["range"] > 5.0
    assert "1σ ellipse" in page.text_content("#legend")
    assert page.evaluate("medusa.hello.slots_from") == "mission"  # --web passes the mission
    assert not live["errors"]


def test_a_confirmed_hold_from_the_page_changes_the_follower_mode(live: dict) -> None:
    page: Page = live["page"]
    page.wait_for_selector('button.cmd[data-action="hold"][data-sysid="1"]', timeout=60_000)
    page.wait_for_function("window.medusa.state.vehicles[0].mode === 'in_formation' || "
                           "window.medusa.state.vehicles[0].mode === 'acquiring'",
                           timeout=30_000)
    page.click('button.cmd[data-action="set_d"][data-sysid="1"]')  # set d asks for d
    assert page.is_visible("#modal-value")
    assert page.text_content("#modal-text") == "Send SET d to vehicle 1?"
    page.click("#modal-yes")  # no d given: nothing is sent, the dialog stays
    assert page.is_visible("#modal")
    page.click("#modal-no")
    assert not page.is_visible("#modal")
    page.click('button.cmd[data-action="hold"][data-sysid="1"]')
    assert not page.is_visible("#modal-value")
    assert page.is_visible("#modal")
    assert page.text_content("#modal-text") == "Send HOLD to vehicle 1?"
    page.click("#modal-yes")
    page.wait_for_function("[...document.querySelectorAll('#log div')].some("
                           "d => d.textContent.endsWith('[1] sent   HOLD'))", timeout=10_000)
    page.wait_for_function("document.querySelector('#vehicles tr[data-sysid=\"1\"] td.mode')"
                           ".textContent === 'hold'", timeout=20_000)
    page.wait_for_function("[...document.querySelectorAll('#log div')].some("
                           "d => d.textContent.includes('DO_PAUSE_CONTINUE: ACCEPTED'))",
                           timeout=10_000)
    assert page.evaluate("medusa.results.map(r => r.action)") == ["hold"]  # no set d went
    page.wait_for_timeout(1500)  # the tracks a little longer for the picture
    shot = FIGURE if os.environ.get("MEDUSA_UPDATE_SCREENSHOT") == "1" else \
        live["folder"] / "web_monitor.png"
    shot.parent.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(shot))
    assert shot.stat().st_size > 20_000
    with page.expect_download(timeout=10_000) as dl:  # a view's PNG export
        page.click('button.png[data-target="map"]')
    png = Path(dl.value.path()).read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5_000
    run = live["run"]
    run.wait(150)  # the run's own record of the follower's modes, once it ended
    modes = (live["out"] / "modes.csv").read_text().splitlines()
    assert any(line.split(",")[1:3] == ["1", "hold"] for line in modes[1:]), modes


def test_the_replay_slider_moves_the_map(live: dict, browser) -> None:
    live["run"].wait(150)  # the run stopped its page: RUN/monitor.tlog is complete
    folder: Path = live["folder"]
    web, url = start_web(["--replay", str(live["out"] / "monitor.tlog")], folder)
    page = browser.new_page(viewport={"width": 1500, "height": 950})
    try:
        page.goto(url)
        page.wait_for_function("window.medusa.state && window.medusa.state.replay", timeout=20_000)
        assert page.is_visible("#replaybar")
        assert "commands unavailable (replay)" in page.text_content("#cmdstate")
        page.click("#play")  # pause
        page.wait_for_function("!window.medusa.state.replay.playing", timeout=10_000)
        box = page.locator("#slider").bounding_box()
        assert box is not None
        seen = []
        for frac in (0.2, 0.9):
            page.mouse.click(box["x"] + frac * box["width"], box["y"] + box["height"] / 2)
            page.wait_for_function(
                f"(r => Math.abs((r.t - r.t0) / (r.t_end - r.t0) - {frac}) < 0.08)"
                "(window.medusa.state.replay)", timeout=10_000)
            page.wait_for_timeout(500)
            seen.append((positions(page), page.eval_on_selector("#map", "c => c.toDataURL()")))
        (early, map_early), (late, map_late) = seen
        assert map_early != map_late
        assert sorted(early) == sorted(late) == [1, 2, 3]
        moved = [abs(late[i][0] - early[i][0]) + abs(late[i][1] - early[i][1]) for i in late]
        assert max(moved) > 5.0, (early, late)  # 70 % of the run apart
    finally:
        page.close()
        stop(web)

