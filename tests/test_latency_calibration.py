"""Calibrating a host-timed modem link's latency from ranges at a known distance."""

from __future__ import annotations

import csv
import random
import subprocess
import sys
from pathlib import Path

import pytest

from medusa_onboard.acoustics.latency import fit_latency

C = 1500.0


def _ranges(n: int, true: float, latency_sum: float, seed: int = 3) -> list[float]:
    """What a link with ``latency_sum`` [s] of undated latency measures: the bias plus the
    channel's 0.2 m noise, and one multipath outlier in ten."""
    rnd = random.Random(seed)
    out = []
    for _ in range(n):
        r = true + C * latency_sum / 2 + rnd.gauss(0.0, 0.2)
        if rnd.random() < 0.1:
            r += rnd.uniform(6.0, 10.0)
        out.append(r)
    return out


def test_the_fit_recovers_the_latency_and_leaves_multipath_out() -> None:
    fit = fit_latency(_ranges(200, 25.0, 0.032), 25.0, C)  # 16 ms on each end
    assert abs(fit.bias - 24.0) < 4 * fit.bias_sigma
    assert fit.per_end == pytest.approx(0.016, abs=0.0005)
    assert fit.spread == pytest.approx(0.2, rel=0.25) and fit.n < 200


def test_too_few_ranges_or_a_bad_distance_is_an_error() -> None:
    with pytest.raises(ValueError, match="at least 2"):
        fit_latency([25.0], 25.0, C)
    with pytest.raises(ValueError, match="positive"):
        fit_latency([25.0, 25.1], 0.0, C)


def _write(path: Path, rows: list[tuple[float, int, float]]) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "t_mid", "leader", "range", "accepted", "heading"])
        for t, leader, r in rows:
            w.writerow([t, t - 0.3, leader, r, 1, 0.0])


def test_cli_prints_what_to_configure_per_leader(tmp_path: Path) -> None:
    rows = [(4.0 * k + 2.0 * (k % 2), 2 + k % 2, r)
            for k, r in enumerate(_ranges(120, 20.0, 0.010))]
    _write(tmp_path / "ranges.csv", rows)
    out = subprocess.run([sys.executable, "-m", "medusa_onboard.daemon.calibrate",
                          str(tmp_path / "ranges.csv"), "--distance", "2=20.0",
                          "--distance", "3=20.0"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    lines = {ln.split()[0]: ln.split() for ln in out.stdout.splitlines()[1:3]}
    for leader in ("2", "3"):
        per_end_ms = float(lines[leader][5])
        assert per_end_ms == pytest.approx(5.0, abs=0.5)


def test_cli_names_a_bad_file(tmp_path: Path) -> None:
    (tmp_path / "ranges.csv").write_text("t,leader\n1.0,two\n")
    out = subprocess.run([sys.executable, "-m", "medusa_onboard.daemon.calibrate",
                          str(tmp_path / "ranges.csv"), "--distance", "2=20"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "ranges.csv" in out.stderr
