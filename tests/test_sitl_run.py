"""Acceptance tests of the multi-process SITL (``medusa-sitl run``): real subprocesses,
real UDP sockets on loopback, lockstep with the world."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sitl.simulate import simulate_mission

ROOT = Path(__file__).parents[1]
MISSIONS = ROOT / "configs" / "missions"
SHORT = """
extends = "{base}"
name = "short_sitl"
duration = 150.0
settle_time = 60.0
[path.lawnmower]
start = [0.0, 0.0]
heading_deg = 90.0
leg_length = 60.0
spacing = 40.0
legs = 1
[criteria]
require_converged = false
"""


def medusa_sitl(*args, **kw):
    return subprocess.run([sys.executable, "-m", "sitl.cli", *args], capture_output=True,
                          text=True, **kw)


def short_mission(tmp_path: Path) -> Path:
    p = tmp_path / "short.toml"
    p.write_text(SHORT.format(base=(MISSIONS / "paper_lawnmower_improved.toml").as_posix()))
    return p


def ports_free(base: int) -> bool:
    for port in [base + 2, base + 3] + [base + 10 * i + k for i in (1, 2, 3) for k in (0, 1, 3)]:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        finally:
            s.close()
    return True


def hog(seconds: float) -> subprocess.Popen:
    """A real CPU load on the machine for the length of a run."""
    return subprocess.Popen([sys.executable, "-c",
                             f"import time\nend = time.time() + {seconds}\n"
                             "while time.time() < end: pass"])


def test_lockstep_run_is_deterministic_under_load_and_pauses(tmp_path):
    mission = short_mission(tmp_path)
    a = medusa_sitl("run", str(mission), "--out", str(tmp_path / "a"), "--port-base", "21000",
                    "--no-figures", "--quiet", timeout=300)
    assert a.returncode in (0, 1), a.stdout + a.stderr
    # second run: the machine loaded by two busy processes, and the follower's daemon
    # paused (SIGSTOP) and resumed a few times, as in a debugger
    hogs = [hog(120) for _ in range(2)]
    try:
        proc = subprocess.Popen([sys.executable, "-m", "sitl.cli", "run", str(mission), "--out",
                                 str(tmp_path / "b"), "--port-base", "21100", "--no-figures",
                                 "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        paused = 0
        deadline = time.monotonic() + 300
        while proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.7)
            pid = _daemon_pid("follower.toml", "21100")
            if pid and paused < 3:
                os.kill(pid, signal.SIGSTOP)
                time.sleep(0.3)
                os.kill(pid, signal.SIGCONT)
                paused += 1
        out, err = proc.communicate(timeout=60)
    finally:
        for h in hogs:
            h.kill()
    assert proc.returncode == a.returncode, out + err
    assert paused >= 1
    ta = (tmp_path / "a" / "truth.csv").read_text()
    tb = (tmp_path / "b" / "truth.csv").read_text()
    assert len(ta.splitlines()) > 1000
    assert ta == tb
    assert ports_free(21000) and ports_free(21100)
    assert _daemon_pid("follower.toml", "21100") is None  # no orphans


def _daemon_pid(config: str, base: str) -> int | None:
    p = subprocess.run(["pgrep", "-f", f"medusa_onboard.daemon --config .*{config}.*"
                        f"--port-base {base}"], capture_output=True, text=True)
    pids = [int(x) for x in p.stdout.split()]
    return pids[0] if pids else None


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_sitl")
    p = medusa_sitl("run", str(MISSIONS / "paper_lawnmower_improved.toml"), "--out", str(out),
                    "--port-base", "21200", "--quiet", timeout=900)
    return p, out


def test_multiprocess_paper_mission_keeps_the_papers_bound(paper_run):
    p, out = paper_run
    assert p.returncode == 0, p.stdout + p.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["delta_max"] < 4.0 and m["following"] and m["converged"]
    for f in ("truth.csv", "estimates.csv", "ranges.csv", "fig_paths.png", "fig_errors.png",
              "fig_speed_heading.png", "fig_ranges.png"):
        assert (out / f).stat().st_size > 0
    logs = out / "logs"
    for name in ("follower", "leader2", "leader3"):
        assert (logs / f"{name}.tlog").stat().st_size > 0
        assert (logs / f"{name}.log").stat().st_size > 0


def test_run_and_simulate_agree(paper_run):
    """Same cores, same world, same frame order: the only difference between the shells is
    the HIL link's float32 sensor values and 1e-7 deg positions (about 1 cm), and the
    radio's float32 gamma. Those perturb the trajectory by centimetres, so the scalar metrics
    must agree within 0.1 m (eps) and 0.25 m (delta, the noisier one), ranges in number
    within 1 %."""
    p, out = paper_run
    assert p.returncode == 0, p.stdout + p.stderr
    run = json.loads((out / "metrics.json").read_text())
    sim = simulate_mission(str(MISSIONS / "paper_lawnmower_improved.toml")).metrics
    assert abs(run["eps_rms"] - sim["eps_rms"]) < 0.1
    assert abs(run["delta_p95"] - sim["delta_p95"]) < 0.25
    assert abs(run["delta_max"] - sim["delta_max"]) < 0.5
    assert abs(run["ranges_ok"] - sim["ranges_ok"]) <= 0.01 * sim["ranges_ok"]
    assert abs(run["sim_seconds"] - sim["sim_seconds"]) < 1.0
    truth_run = np.genfromtxt(out / "truth.csv", delimiter=",", names=True)
    assert len(truth_run) > 10000
