"""The in-process simulator end to end: outputs, determinism, exit codes, flag checks."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from conftest import MISSIONS

from sitl.cli import main
from sitl.simulate import simulate_mission

PAPER = MISSIONS / "paper_lawnmower.toml"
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
# the same short path on the improved paper mission: an extends chain of three files
SHORT_CHAIN = SHORT.replace('name = "short"', 'name = "short_chain"').replace(
    "[channel]\nrange_sigma = 0.2\n", "")


@pytest.fixture(scope="module")
def short_mission(mission_file: Callable[..., Path]) -> Path:
    return mission_file(SHORT, name="short.toml")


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


def test_cli_writes_every_output_and_exit_code_follows_the_criteria(short_mission, tmp_path,
                                                                    medusa_sitl):
    out = tmp_path / "run"
    p = medusa_sitl("simulate", short_mission, "--out", out, "--seed", "2", timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    for f in ("metrics.json", "truth.csv", "estimates.csv", "ranges.csv", "fig_paths.png",
              "fig_errors.png", "fig_speed_heading.png", "fig_ranges.png", "mission.toml"):
        assert (out / f).stat().st_size > 0, f
    m = json.loads((out / "metrics.json").read_text())
    for k in ("eps_rms", "eps_max", "delta_rms", "delta_p95", "delta_max", "converged",
              "following", "ranges_requested", "ranges_ok", "ranges_rejected", "sim_seconds",
              "wall_seconds", "real_time_factor"):
        assert k in m
    assert m["seed"] == 2 and m["passed"] is True
    with (out / "truth.csv").open() as f:
        header = next(csv.reader(f))
    assert header == ["t"] + [f"{k}{i}" for i in (1, 2, 3) for k in ("x", "y", "psi", "u")] + [
        "z1"]
    with (out / "estimates.csv").open() as f:
        header = next(csv.reader(f))
    assert {"t", "z2_hat", "z3_hat", "psi_f_hat", "v_ref", "psi_ref"} <= set(header)

    strict = tmp_path / "strict.toml"
    strict.write_text(short_mission.read_text() + "[criteria]\ndelta_max = 0.01\n")
    p = medusa_sitl("simulate", strict, "--out", tmp_path / "s", "--no-figures", "--quiet",
                    timeout=120)
    assert p.returncode == 1 and "delta_max" in p.stdout


def test_cli_bad_config_exits_2_with_file_and_key(tmp_path, mission_file, medusa_sitl):
    bad = mission_file(SHORT + "[formation]\nd = 0.0\n", name="bad.toml")
    p = medusa_sitl("simulate", bad, "--out", tmp_path / "o", timeout=60)
    assert p.returncode == 2
    assert str(bad) in p.stderr and "formation.d" in p.stderr
    assert not (tmp_path / "o").exists()


def test_run_folder_alone_reproduces_the_run(tmp_path, mission_file):
    """OUT/mission.toml is the whole mission (the extends chain merged, the seed given on the
    command line written out): simulated from a folder holding only it, the run is the
    same, byte for byte."""
    chain = mission_file(SHORT_CHAIN, extends="paper_lawnmower_improved.toml")
    a = tmp_path / "a"
    assert main(["simulate", str(chain), "--out", str(a), "--seed", "5", "--no-figures",
                 "--quiet"]) == 0
    alone = tmp_path / "elsewhere" / "mission.toml"
    alone.parent.mkdir()
    shutil.copy(a / "mission.toml", alone)
    resolved = tomllib.loads(alone.read_text())
    assert "extends" not in resolved and resolved["seed"] == 5
    assert resolved["follower"]["core"]["latency_compensation"] is True  # from the chain
    b = tmp_path / "b"
    assert main(["simulate", str(alone), "--out", str(b), "--no-figures", "--quiet"]) == 0
    assert (a / "truth.csv").read_bytes() == (b / "truth.csv").read_bytes()
    assert (a / "ranges.csv").read_bytes() == (b / "ranges.csv").read_bytes()
    assert json.loads((b / "metrics.json").read_text())["seed"] == 5


def test_progress_bar_reaches_100_percent_when_the_mission_ends_early(short_mission,
                                                                      tmp_path, capsys):
    assert main(["simulate", str(short_mission), "--out", str(tmp_path / "o"),
                 "--no-figures"]) == 0
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert m["sim_seconds"] < 300.0 - 10.0  # the leaders reached the end before duration
    last = capsys.readouterr().err.split("\r")[-1]
    t_end = round(m["sim_seconds"])
    assert "100%" in last and f"{t_end}/{t_end} sim s" in last, last


# ------------------------------------------------------------------ flags checked before work
def unwritable_folder(tmp_path: Path) -> Path:
    """A folder nobody may create files in: mode 0o500, or /sys for root (root ignores
    mode bits; sysfs refuses new files to everyone)."""
    if os.geteuid() == 0:
        return Path("/sys")
    d = tmp_path / "read_only"
    d.mkdir()
    d.chmod(0o500)
    return d


@pytest.mark.parametrize("where", ["existing file", "below a file", "unwritable folder"])
def test_out_that_cannot_be_written_is_refused_before_the_mission_runs(where, tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("keep me\n")
    out = {"existing file": afile, "below a file": afile / "run",
           "unwritable folder": unwritable_folder(tmp_path) / "run"}[where]
    # the paper mission and no --quiet: had it started, its progress bar would be on stderr
    assert main(["simulate", str(PAPER), "--out", str(out)]) == 2
    cap = capsys.readouterr()
    assert f"--out {out}" in cap.err
    assert "sim s" not in cap.err and cap.out == ""  # not one frame was simulated
    assert afile.read_text() == "keep me\n"


def test_out_on_a_file_through_the_console_script(tmp_path, medusa_sitl):
    afile = tmp_path / "afile"
    afile.write_text("")
    p = medusa_sitl("simulate", PAPER, "--out", afile, timeout=60)
    assert p.returncode == 2, p.stdout + p.stderr
    assert f"--out {afile}: exists and is not a folder" in p.stderr
    assert "Traceback" not in p.stderr and p.stdout == ""


@pytest.mark.parametrize("seed", ["-1", "1.5", "one"])
def test_bad_seed_is_blamed_on_the_flag_not_the_mission(seed, tmp_path, capsys):
    assert main(["simulate", str(PAPER), "--out", str(tmp_path / "o"), "--seed", seed]) == 2
    err = capsys.readouterr().err
    assert "argument --seed" in err and repr(seed) in err
    assert str(PAPER) not in err  # today's message blamed the mission file
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("what", ["missing", "a folder"])
def test_mission_that_is_not_a_file_is_named(what, tmp_path, capsys):
    mission = tmp_path / "nope.toml" if what == "missing" else tmp_path
    assert main(["simulate", str(mission), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"medusa-sitl: {mission}: " in err
    assert ("not found" if what == "missing" else "not a mission file") in err


HEAVY = ("numpy", "pydantic", "scipy", "filterpy", "matplotlib", "medusa_onboard.dialect.medusa")


@pytest.mark.parametrize("argv, exit_code, allowed", [
    (["--help"], 0, ()),
    (["simulate", "MISSION", "--out", "OUT", "--seed", "-1"], 2, ()),
    (["simulate", "MISSING.toml", "--out", "OUT"], 2, ()),
    (["simulate", "BAD", "--out", "OUT"], 2, ("numpy", "pydantic")),  # mission validated
])
def test_help_and_config_errors_import_only_what_they_need(argv, exit_code, allowed, tmp_path,
                                                           mission_file):
    """What makes ``--help`` and configuration errors answer at once: the simulator's heavy
    dependencies are not imported before they are needed."""
    bad = mission_file(SHORT + "[formation]\nd = 0.0\n", name="bad.toml")
    argv = [{"MISSION": str(PAPER), "OUT": str(tmp_path / "o"), "BAD": str(bad),
             "MISSING.toml": str(tmp_path / "missing.toml")}.get(a, a) for a in argv]
    code = (f"import json, sys\nfrom sitl.cli import main\nrc = main({argv!r})\n"
            f"print(rc, json.dumps([m for m in {HEAVY!r} if m in sys.modules]))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=60)
    rc, loaded = p.stdout.strip().splitlines()[-1].split(" ", 1)
    assert int(rc) == exit_code, p.stdout + p.stderr
    assert set(json.loads(loaded)) <= set(allowed), loaded


def test_paper_mission_meets_the_papers_bound():
    """The seed paper's simulation: delta stays under 4 m after settling (Fig. 5)."""
    m = simulate_mission(str(PAPER), seed=1).metrics
    assert m["delta_max"] < 4.0 and m["following"] and m["converged"]
    assert m["ranges_ok"] >= 0.99 * m["ranges_requested"]


# ------------------------------------------------------------------ the follower's modes
def test_modes_csv_has_waiting_acquiring_in_formation_in_order(tmp_path, mission_file):
    """The short mission cut to 150 s: modes.csv in the run folder, one row per transition
    of the follower (sysid 1), the first its initial mode at t = 0."""
    short = mission_file(SHORT.replace("duration = 300.0", "duration = 150.0"),
                         name="short_150.toml")
    out = tmp_path / "run"
    assert main(["simulate", str(short), "--out", str(out), "--no-figures", "--quiet"]) in (0, 1)
    with (out / "modes.csv").open(newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["t", "sysid", "mode", "reason"]
    assert [r[2] for r in rows[1:] if r[1] != "1"] == ["following", "following"]  # leaders
    rows = [rows[0]] + [r for r in rows[1:] if r[1] == "1"]
    assert [r[2] for r in rows[1:]] == ["waiting", "acquiring", "in_formation"]
    assert rows[1] == ["0", "1", "waiting", "initial mode"]
    times = [float(r[0]) for r in rows[1:]]
    assert times == sorted(times) and 0.0 < times[1] < 5.0 and times[2] < 150.0
    assert rows[3][3].startswith("|eps_hat|, |delta_hat| within 3.0 m for 20.0 s")


def test_no_range_ever_stays_waiting_with_the_thrusters_off(short_mission):
    """Every frame lost: the follower stays waiting for the whole run and never moves."""
    r = simulate_mission(str(short_mission), seed=1,
                         overrides={"duration": 150.0, "channel": {"loss_prob": 1.0}})
    assert [m for m in r.modes if m[1] == 1] == [(0.0, 1, "waiting", "initial mode")]
    assert r.metrics["ranges_ok"] == 0
    assert np.all(r.truth["u1"] == 0.0)
    assert np.all(r.estimates["v_ref"] == 0.0)


def test_scoring_and_the_multiprocess_run_import_no_matplotlib():
    """Every process that scores a run without figures (the orchestrator of ``medusa-sitl
    run``, a campaign worker, ``simulate --no-figures``) starts without matplotlib (about
    half a second of CPU each): only the figure modules import it."""
    code = ("import sys\nimport sitl.results.scoring, sitl.multiprocess.run, sitl.campaign.jobs"
            "\nprint('matplotlib' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=60)
    assert p.stdout.strip() == "False", p.stdout + p.stderr
