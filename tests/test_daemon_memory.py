"""What a daemon's process loads: its filters from filterpy, without scipy.stats.

Real processes: a follower daemon (profile ``sim``, waiting for a world that never comes)
whose ``/proc/PID/maps`` says which compiled extensions it loaded; Python subprocesses that
build the filters with and without :mod:`medusa_onboard.daemon.lazy_filterpy` and compare
the numbers.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import free_port_base, free_udp_port
from test_daemon import MISSION, REPO, VEHICLES

linux_only = pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs /proc")


def _maps_when_waiting(tmp_path: Path) -> str:
    """Start a follower daemon, wait (at most 90 s) until it waits for the world, return its
    memory map, stop it with SIGTERM (exit 0)."""
    out = tmp_path / "daemon.out"
    with out.open("wb") as f:
        p = subprocess.Popen(
            [sys.executable, "-m", "medusa_onboard.daemon", "--config",
             str(VEHICLES / "follower.toml"), "--profile", "sim", "--mission",
             str(MISSION), "--port-base", str(free_port_base()), "--gcs-port",
             str(free_udp_port()), "--log-dir", str(tmp_path / "logs")],
            cwd=REPO, stdout=f, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 90.0
        while b"waiting for the first sensor frame" not in out.read_bytes():
            assert p.poll() is None, out.read_text()
            assert time.monotonic() < deadline, out.read_text()
            time.sleep(0.2)
        maps = Path(f"/proc/{p.pid}/maps").read_text()
    finally:
        p.send_signal(signal.SIGTERM)
        code = p.wait(timeout=30)
    assert code == 0, out.read_text()
    return maps


@linux_only
def test_a_follower_daemon_has_its_filters_without_scipy_stats(tmp_path: Path) -> None:
    maps = _maps_when_waiting(tmp_path)
    # its range filters are built (filterpy.common loads scipy.linalg for block_diag)...
    assert "/scipy/linalg/" in maps
    # ...and neither scipy.stats nor scipy.sparse (filterpy.stats) came with them
    assert "/scipy/stats/" not in maps and "/scipy/sparse/" not in maps


FILTERS = """
import json, sys
if sys.argv[1] == "lazy":
    from medusa_onboard.daemon.lazy_filterpy import install
    assert install() and not install()  # once: the second call finds them imported
from medusa_onboard.estimation.range_filter import CVFilterConfig, HybridCVFilter
from filterpy.kalman import KalmanFilter
f = HybridCVFilter(CVFilterConfig(process_noise=0.05))
out = [f.update(0.37 * k, 10.0 + 0.02 * k * k, sigma=0.3 + 0.01 * k) for k in range(60)]
out.append(f.estimate(30.0))
kf = KalmanFilter(dim_x=2, dim_z=1)
import numpy as np
kf.H = np.array([[1.0, 0.0]])
kf.predict()
kf.update(1.5)
heavy = sorted(m for m in ("scipy.stats", "scipy.sparse", "filterpy.kalman.UKF")
               if m in sys.modules)
ll = kf.log_likelihood  # filterpy.stats.logpdf: the real one, imported now
from filterpy.kalman import UnscentedKalmanFilter  # any other name: the whole package
print(json.dumps({"out": repr(out), "ll": repr(ll), "heavy": heavy,
                  "ukf": UnscentedKalmanFilter.__module__}))
"""


def _filters(mode: str) -> dict:
    p = subprocess.run([sys.executable, "-c", FILTERS, mode], cwd=REPO, capture_output=True,
                       text=True, timeout=180)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


def test_lazy_filterpy_gives_the_same_numbers_and_the_rest_of_the_library() -> None:
    lazy, full = _filters("lazy"), _filters("full")
    assert lazy["heavy"] == [] and full["heavy"] == ["filterpy.kalman.UKF", "scipy.sparse",
                                                     "scipy.stats"]
    assert lazy["out"] == full["out"] and lazy["ll"] == full["ll"]
    assert lazy["ukf"] == full["ukf"] == "filterpy.kalman.UKF"
