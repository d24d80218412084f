"""The in-process simulator end to end: outputs, determinism, exit codes."""

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sitl.simulate import simulate_mission

ROOT = Path(__file__).parents[1]
PAPER = ROOT / "configs" / "missions" / "paper_lawnmower.toml"
SHORT = """
name = "short"
duration = 300.0
settle_time = 60.0
[path.lawnmower]
start = [0.0, 0.0]
heading_deg = 90.0
leg_length = 120.0
spacing = 40.0
legs = 1
[channel]
range_sigma = 0.2
"""


@pytest.fixture(scope="module")
def short_mission(tmp_path_factory):
    p = tmp_path_factory.mktemp("m") / "short.toml"
    p.write_text(SHORT)
    return p


def medusa_sitl():
    exe = shutil.which("medusa-sitl")
    return [exe] if exe else [sys.executable, "-m", "sitl.cli"]


def test_same_seed_same_run_other_seed_other_run(short_mission):
    a = simulate_mission(str(short_mission), seed=3)
    b = simulate_mission(str(short_mission), seed=3)
    c = simulate_mission(str(short_mission), seed=4)
    assert np.array_equal(a.truth, b.truth)
    assert np.array_equal(a.ranges, b.ranges)
    assert not np.array_equal(a.truth, c.truth)


def test_short_mission_converges_behind_the_leaders(short_mission):
    r = simulate_mission(str(short_mission), seed=1)
    m = r.metrics
    assert m["following"] and m["converged"]
    assert m["delta_max"] < 4.0 and m["eps_max"] < 2.0
    # an ideal channel loses nothing; the last ping may still be in flight at the end
    assert m["ranges_timeout"] == 0
    assert m["ranges_ok"] >= m["ranges_requested"] - 1
    # ranges carry the channel's noise, sigma 0.2 m
    assert 0.1 < m["range_error_rms"] < 0.3
    # latency of a range: turnaround/2 + reply airtime + processing + up to one frame
    assert 0.45 < m["range_latency_mean"] < 0.7
    # the leaders stay d apart
    assert m["leaders_gap_max"] < 0.5


def test_cli_writes_every_output_and_exit_code_follows_the_criteria(short_mission, tmp_path):
    out = tmp_path / "run"
    p = subprocess.run([*medusa_sitl(), "simulate", str(short_mission), "--out", str(out),
                        "--seed", "2"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    for f in ("metrics.json", "truth.csv", "estimates.csv", "ranges.csv", "fig_paths.png",
              "fig_errors.png", "fig_speed_heading.png", "fig_ranges.png", "mission.toml"):
        assert (out / f).stat().st_size > 0, f
    m = json.loads((out / "metrics.json").read_text())
    for k in ("eps_rms", "eps_max", "delta_rms", "delta_p95", "delta_max", "converged",
              "following", "ranges_requested", "ranges_ok", "outliers_rejected", "sim_seconds",
              "wall_seconds", "real_time_factor"):
        assert k in m
    assert m["seed"] == 2 and m["passed"] is True
    with (out / "truth.csv").open() as f:
        header = next(csv.reader(f))
    assert header == ["t"] + [f"{k}{i}" for i in (1, 2, 3) for k in ("x", "y", "psi", "u")]
    with (out / "estimates.csv").open() as f:
        header = next(csv.reader(f))
    assert {"t", "z2_hat", "z3_hat", "psi_f_hat", "v_ref", "psi_ref"} <= set(header)

    strict = tmp_path / "strict.toml"
    strict.write_text(short_mission.read_text() + "[criteria]\ndelta_max = 0.01\n")
    p = subprocess.run([*medusa_sitl(), "simulate", str(strict), "--out", str(tmp_path / "s"),
                        "--no-figures", "--quiet"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 1 and "delta_max" in p.stdout


def test_cli_bad_config_exits_2_with_file_and_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(SHORT + "[formation]\nd = 0.0\n")
    p = subprocess.run([*medusa_sitl(), "simulate", str(bad), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert str(bad) in p.stderr and "formation.d" in p.stderr
    assert not (tmp_path / "o").exists()


def test_paper_mission_meets_the_papers_bound():
    """The seed paper's simulation: delta stays under 4 m after settling (Fig. 5)."""
    m = simulate_mission(str(PAPER), seed=1).metrics
    assert m["delta_max"] < 4.0 and m["following"] and m["converged"]
    assert m["ranges_ok"] >= 0.99 * m["ranges_requested"]
