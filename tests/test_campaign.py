"""``medusa-sitl sweep``: the grid, the local pool and a Dask cluster, resume, failed runs,
reproduction of a run from its folder, several mission files in one sweep, flags checked
before any run.

Short missions (150 s on the improved paper mission, settled after 60 s like the real ones:
the robust start takes up to about 55 s at 30 % exchange loss) keep each run under a second
or two.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import socket
import subprocess
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path

import pytest

from sitl.campaign.engines import InProcess
from sitl.campaign.grid import (
    MAX_ID_LENGTH,
    GridError,
    Param,
    check_params,
    check_sets,
    expand,
    format_value,
    mission_param,
    overrides,
    parse_scalar,
    parse_set,
    run_id,
)
from sitl.campaign.report import WALL_TIME_COLUMNS, read_runs_csv
from sitl.campaign.sweep import SweepSpec, run_sweep
from sitl.cli import main

SHORT = "duration = 150.0\nsettle_time = 60.0\n"
SWEEP = ("--seeds", "2", "--set", "formation.d=12.0,14.0",
         "--set", "follower.core.formation.khp=0.1,0.2")
IDS = [f"follower.core.formation.khp={k}__formation.d={d}__seed={s}"
       for d in ("12.0", "14.0") for k in ("0.1", "0.2") for s in (1, 2)]  # grid order
RUN_FILES = {"mission.toml", "metrics.json", "truth.csv", "estimates.csv", "ranges.csv",
             "modes.csv"}
LOSS = ("--seeds", "2", "--set", "channel.exchange_loss=0.0,0.3")
MISSION_IDS = [f"channel.exchange_loss={x}__mission={m}__seed={s}"
               for m in ("calm", "rough") for x in ("0.0", "0.3") for s in (1, 2)]


# ------------------------------------------------------------------ the grid (unit)
def test_values_are_toml_scalars_and_a_bare_word_is_a_string():
    p = parse_set('follower.core.heading_source=ranges,"piggyback",13,13.0,true,inf,-1.5')
    assert p.key == "follower.core.heading_source"
    assert p.values == ("ranges", "piggyback", 13, 13.0, True, math.inf, -1.5)
    assert [type(v) for v in p.values[2:5]] == [int, float, bool]
    for bad in ("formation.d", "formation.d=", "formation.d=1,,2", "formation..d=1",
                "=1", "formation.d=[1]", "formation.d=1,1", "formation.d=1979-05-27"):
        with pytest.raises(ValueError):
            parse_set(bad)


@pytest.mark.parametrize("value", [13, 13.0, 0.1, -1.0, True, False, math.inf, "ranges",
                                   "13", "two words", "", 'a"quote'])
def test_a_written_value_reads_back_as_itself(value):
    back = parse_scalar(format_value(value)) if value != "" else ""
    assert back == value and type(back) is type(value)
    if value == "":
        assert format_value(value) == '""'


def test_dotted_keys_become_nested_override_tables():
    assert overrides({"channel.loss_prob": 0.2, "follower.core.formation.khp": 0.1,
                      "follower.core.stale_after": 10.0, "duration": 60.0}) == {
        "channel": {"loss_prob": 0.2},
        "follower": {"core": {"formation": {"khp": 0.1}, "stale_after": 10.0}},
        "duration": 60.0,
    }


def test_the_grid_is_the_product_in_flag_order_times_seeds_one_to_n():
    a, b = Param("formation.d", (12.0, 13.0)), Param("channel.loss_prob", (0.0, 0.1, 0.2))
    points = expand([a, b], 2)
    assert len(points) == 12
    assert [(p.params, p.seed) for p in points[:3]] == [
        ((("formation.d", 12.0), ("channel.loss_prob", 0.0)), 1),
        ((("formation.d", 12.0), ("channel.loss_prob", 0.0)), 2),
        ((("formation.d", 12.0), ("channel.loss_prob", 0.1)), 1),
    ]
    assert points[-1].seed == 2 and dict(points[-1].params) == {"formation.d": 13.0,
                                                                "channel.loss_prob": 0.2}
    assert points[1].overrides == {"formation": {"d": 12.0}, "channel": {"loss_prob": 0.0}}
    ids = [p.run_id for p in points]
    assert len(set(ids)) == 12
    assert ids[0] == "channel.loss_prob=0.0__formation.d=12.0__seed=1"
    # the id depends on the values only, not on the order of the flags
    assert {p.run_id for p in expand([b, a], 2)} == set(ids)
    assert [p.run_id for p in expand([], 3)] == ["seed=1", "seed=2", "seed=3"]


def test_ids_of_values_unfit_for_a_folder_are_hashed_and_stay_distinct():
    ids = {run_id([("name", v)], 1) for v in ("a/b", "a b", "a-b", "a" * 300)}
    assert len(ids) == 4 and "name=a-b__seed=1" in ids
    for i in ids:
        assert len(i) <= MAX_ID_LENGTH and "/" not in i and " " not in i
    assert run_id([("name", "a/b")], 1) == run_id([("name", "a/b")], 1)  # stable


@pytest.mark.parametrize("keys, flag", [
    (["seed"], "--set seed"),
    (["formation.d", "formation.d"], "--set formation.d: given twice"),
    (["formation", "formation.d"], "--set formation.d: conflicts with --set formation"),
])
def test_keys_that_cannot_be_swept_together(keys, flag):
    with pytest.raises(GridError, match=flag):
        check_params([Param(k, (1.0,)) for k in keys])


def test_several_mission_files_are_one_more_key_first_in_the_grid():
    assert mission_param([Path("a/x.toml")]) is None  # one file: no such key
    m = mission_param([Path("a/calm.toml"), Path("b/rough.toml")])
    assert m == Param("mission", ("calm", "rough"))
    points = expand([m, Param("formation.d", (12.0, 13.0))], 1)
    assert [dict(p.params)["mission"] for p in points] == ["calm", "calm", "rough", "rough"]
    assert points[0].run_id == "formation.d=12.0__mission=calm__seed=1"
    assert points[0].overrides == {"formation": {"d": 12.0}}  # picks the file, sets no key
    assert points[0].mission == "calm" and expand([], 1)[0].mission is None
    with pytest.raises(GridError, match="MISSION a/calm.toml and b/calm.toml: both are named "
                       "'calm'"):
        mission_param([Path("a/calm.toml"), Path("b/calm.toml")])
    with pytest.raises(GridError, match="--set mission: the missions are the mission files"):
        check_sets([Param("mission", ("a",))])


# ------------------------------------------------------------------ campaigns (console script)
@pytest.fixture(scope="module")
def short_mission(mission_file: Callable[..., Path]) -> Path:
    return mission_file(SHORT, extends="paper_lawnmower_improved.toml", name="short.toml")


@pytest.fixture(scope="module")
def pool_sweep(short_mission, medusa_sitl, tmp_path_factory) -> tuple[Path, str]:
    """The 2 x 2 x 2-seed sweep on the local pool of two workers: (DIR, stdout)."""
    out = tmp_path_factory.mktemp("pool") / "sweep"
    p = medusa_sitl("sweep", short_mission, *SWEEP, "--out", out, "--workers", "2",
                    timeout=240)
    assert p.returncode == 0, p.stdout + p.stderr
    return out, p.stdout


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_a_sweep_on_the_local_pool_writes_every_output(pool_sweep):
    out, stdout = pool_sweep
    assert "8 run on 2 local worker processes" in stdout and "-> PASS" in stdout
    rows = _rows(out / "runs.csv")
    assert [r["run_id"] for r in rows] == IDS
    head = list(rows[0])
    assert head[:6] == ["run_id", "formation.d", "follower.core.formation.khp", "seed",
                        "status", "error"]
    metrics = json.loads((out / "runs" / IDS[0] / "metrics.json").read_text())
    nested = {k for k, v in metrics.items() if isinstance(v, dict)}  # per pair: the json's
    assert {"closest_approach", "closest_approach_settled"} <= nested
    assert set(head[6:]) == set(metrics) - {"seed"} - nested  # every flat metric
    for r in rows:
        m = json.loads((out / "runs" / r["run_id"] / "metrics.json").read_text())
        assert r["status"] == "passed" and r["error"] == ""
        assert float(r["eps_rms"]) == m["eps_rms"] and int(r["seed"]) == m["seed"]
        assert set(os.listdir(out / "runs" / r["run_id"])) == RUN_FILES  # no figures
    assert {(r["formation.d"], r["follower.core.formation.khp"]) for r in rows} == {
        ("12.0", "0.1"), ("12.0", "0.2"), ("14.0", "0.1"), ("14.0", "0.2")}
    summary = (out / "summary.md").read_text()
    table = [ln for ln in summary.splitlines() if ln.startswith("| 1")]
    assert len(table) == 4 and all("| 2/2 | 2/2 |" in ln for ln in table)
    for m in ("eps_rms", "eps_max", "delta_p95", "delta_max", "following_fraction"):
        assert f"{m} mean | {m} worst" in summary
        for key in ("formation.d", "follower.core.formation.khp"):
            png = out / f"plot_{m}_vs_{key}.png"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(out.glob("runs/.*"))  # no partial folder left behind


def test_a_second_invocation_redoes_only_what_is_missing(pool_sweep, short_mission,
                                                         medusa_sitl, tmp_path):
    out = tmp_path / "again"
    shutil.copytree(pool_sweep[0], out)
    stamp = {i: (out / "runs" / i / "metrics.json").stat().st_mtime_ns for i in IDS}
    csv_before = (out / "runs.csv").read_bytes()
    p = medusa_sitl("sweep", short_mission, *SWEEP, "--out", out, "--quiet", timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "0 run on" in p.stdout and "8 taken from an earlier invocation" in p.stdout
    assert all((out / "runs" / i / "metrics.json").stat().st_mtime_ns == stamp[i] for i in IDS)
    assert (out / "runs.csv").read_bytes() == csv_before
    # a run whose metrics are gone is done again, and only that one
    (out / "runs" / IDS[3] / "metrics.json").unlink()
    p = medusa_sitl("sweep", short_mission, *SWEEP, "--out", out, "--quiet", "--workers", "2",
                    timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "1 run on" in p.stdout and "7 taken from an earlier invocation" in p.stdout
    assert all((out / "runs" / i / "metrics.json").stat().st_mtime_ns == stamp[i]
               for i in IDS if i != IDS[3])
    assert read_runs_csv(out / "runs.csv") == read_runs_csv(pool_sweep[0] / "runs.csv")


def assert_reproduces_alone(src, tmp_path) -> None:
    """The run folder ``src``'s mission.toml, copied alone, repeats its truth and ranges."""
    alone = tmp_path / "alone" / "mission.toml"
    alone.parent.mkdir()
    shutil.copy(src / "mission.toml", alone)
    again = tmp_path / "again"
    assert main(["simulate", str(alone), "--out", str(again), "--no-figures", "--quiet"]) == 0
    assert (again / "truth.csv").read_bytes() == (src / "truth.csv").read_bytes()
    assert (again / "ranges.csv").read_bytes() == (src / "ranges.csv").read_bytes()


def test_a_run_folder_alone_reproduces_the_run(pool_sweep, tmp_path):
    assert_reproduces_alone(pool_sweep[0] / "runs" / IDS[5], tmp_path)


def test_the_same_sweep_on_a_dask_cluster_gives_the_same_runs(pool_sweep, short_mission,
                                                              medusa_sitl, tmp_path):
    """A real LocalCluster (two worker processes, one thread each, on loopback) started
    here: the same rows as the local pool, wall-time columns aside."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0") as cluster:
        p = medusa_sitl("sweep", short_mission, *SWEEP, "--out", tmp_path / "dask", "--quiet",
                        "--scheduler", cluster.scheduler_address, timeout=240)
    assert p.returncode == 0, p.stdout + p.stderr
    assert f"8 run on Dask scheduler {cluster.scheduler_address}" in p.stdout
    assert read_runs_csv(tmp_path / "dask" / "runs.csv") == read_runs_csv(
        pool_sweep[0] / "runs.csv")
    assert set(WALL_TIME_COLUMNS) <= set(_rows(tmp_path / "dask" / "runs.csv")[0])
    for i in IDS[:2]:
        assert ((tmp_path / "dask" / "runs" / i / "truth.csv").read_bytes()
                == (pool_sweep[0] / "runs" / i / "truth.csv").read_bytes())


def test_failed_runs_are_recorded_and_the_others_done(mission_file, tmp_path, capsys):
    """d = -1 is a configuration error of those runs; a 10 m path ends before the settle
    time, so that run raises in its worker; the last run passes."""
    mission = mission_file(SHORT + "[path.lawnmower]\nlegs = 1\n",
                           extends="paper_lawnmower_improved.toml")
    out = tmp_path / "sweep"
    rc = main(["sweep", str(mission), "--seeds", "1", "--set", "formation.d=13.0,-1.0",
               "--set", "path.lawnmower.leg_length=120.0,10.0", "--out", str(out),
               "--workers", "2", "--quiet"])
    cap = capsys.readouterr()
    assert rc == 1, cap.out + cap.err
    rows = {(r["formation.d"], r["path.lawnmower.leg_length"]): r
            for r in _rows(out / "runs.csv")}
    assert len(rows) == 4
    ok = rows[("13.0", "120.0")]
    assert ok["status"] == "passed" and (out / "runs" / ok["run_id"] / "truth.csv").is_file()
    for length in ("120.0", "10.0"):
        bad = rows[("-1.0", length)]
        assert bad["status"] == "error" and bad["eps_rms"] == ""
        assert f"{mission}: formation.d: " in bad["error"]
        assert not (out / "runs" / bad["run_id"]).exists()
    raised = rows[("13.0", "10.0")]
    assert raised["status"] == "error"
    assert raised["error"] == "ValueError: the run ended before the settle time"
    folder = out / "runs" / raised["run_id"]
    assert set(os.listdir(folder)) == {"mission.toml", "error.txt"}  # it can be repeated
    assert "Traceback" in (folder / "error.txt").read_text()
    assert "3 could not run" in cap.out and "-> FAIL" in cap.out
    assert f"run {raised['run_id']}: ValueError" in cap.err
    summary = (out / "summary.md").read_text()
    assert "## Runs that did not pass" in summary and raised["run_id"] in summary


def test_figures_on_request_in_this_process(short_mission, tmp_path, capsys):
    """``--workers 1`` runs in the command's own process; ``--figures`` draws each run's
    figures, and a folder without them is not taken as done when they are asked for."""
    out = tmp_path / "sweep"
    args = ["sweep", str(short_mission), "--seeds", "1", "--out", str(out), "--quiet",
            "--workers", "1"]
    assert main(args) == 0
    assert "1 run on this process" in capsys.readouterr().out
    assert not list(out.glob("runs/seed=1/fig_*.png"))
    assert not list(out.glob("plot_*.png"))  # nothing swept, nothing to plot against
    assert main([*args, "--figures"]) == 0
    assert "1 run on this process" in capsys.readouterr().out
    assert (out / "runs" / "seed=1" / "fig_paths.png").is_file()
    assert main([*args, "--figures"]) == 0
    assert "0 run on" in capsys.readouterr().out


# ------------------------------------------------------------------ several missions
@pytest.fixture(scope="module")
def two_missions(mission_file: Callable[..., Path]) -> tuple[Path, Path]:
    """calm (the improved paper mission) and rough (harsh, improved), both short."""
    return (mission_file(SHORT + 'name = "calm"\n', extends="paper_lawnmower_improved.toml",
                         name="calm.toml"),
            mission_file(SHORT + 'name = "rough"\n', extends="harsh_improved.toml",
                         name="rough.toml"))


@pytest.fixture(scope="module")
def mission_sweep(two_missions, medusa_sitl, tmp_path_factory) -> tuple[Path, str]:
    """calm and rough x channel.exchange_loss 0.0, 0.3 x 2 seeds: (DIR, stdout)."""
    out = tmp_path_factory.mktemp("missions") / "sweep"
    p = medusa_sitl("sweep", *two_missions, *LOSS, "--out", out, "--workers", "2", "--quiet",
                    timeout=240)
    assert p.returncode == 0, p.stdout + p.stderr
    return out, p.stdout


def test_a_sweep_of_two_missions_has_the_mission_as_its_first_key(mission_sweep, two_missions):
    out, stdout = mission_sweep
    assert "8 runs (2 missions x 2 parameter sets x seeds 1..2), 8 run on" in stdout
    assert f"sweep of calm ({two_missions[0]}), rough ({two_missions[1]})" in stdout
    rows = _rows(out / "runs.csv")
    assert [r["run_id"] for r in rows] == MISSION_IDS
    assert list(rows[0])[:6] == ["run_id", "mission", "channel.exchange_loss", "seed",
                                 "status", "error"]
    assert [(r["mission"], r["channel.exchange_loss"]) for r in rows[::2]] == [
        ("calm", "0.0"), ("calm", "0.3"), ("rough", "0.0"), ("rough", "0.3")]
    assert all(r["status"] == "passed" for r in rows)
    harsh_frame_loss = 0.2254  # rough's file, per frame; exchange_loss replaces it
    for r in rows:
        run = out / "runs" / r["run_id"]
        mission = tomllib.loads((run / "mission.toml").read_text())
        assert mission["name"] == r["mission"]  # each run comes from its own file
        assert mission["channel"]["exchange_loss"] == float(r["channel.exchange_loss"])
        assert mission["channel"].get("loss_prob", 0.0) == (
            harsh_frame_loss if r["mission"] == "rough" else 0.0)
    summary = (out / "summary.md").read_text()
    assert "Swept: `mission` = calm, rough; `channel.exchange_loss` = 0.0, 0.3;" in summary
    assert "| mission | channel.exchange_loss | seeds run | passed |" in summary
    table = [ln for ln in summary.splitlines() if ln.startswith(("| calm", "| rough"))]
    assert [ln.split(" | ")[:4] for ln in table] == [
        ["| calm", "0.0", "2/2", "2/2"], ["| calm", "0.3", "2/2", "2/2"],
        ["| rough", "0.0", "2/2", "2/2"], ["| rough", "0.3", "2/2", "2/2"]]
    pngs = sorted(p.name for p in out.glob("plot_*.png"))
    assert pngs == sorted(f"plot_{m}_vs_channel.exchange_loss.png" for m in (
        "eps_rms", "eps_max", "delta_p95", "delta_max", "following_fraction"))


def test_each_plot_of_two_missions_has_one_curve_per_mission(mission_sweep, two_missions):
    """The API with a tuple of files, on the campaign folder: every run is taken from it,
    and the plots get one curve per mission, labelled by its stem."""
    from sitl.campaign.plots import curves

    out = mission_sweep[0]
    before = (out / "runs.csv").read_bytes()
    spec = SweepSpec(two_missions, (Param("channel.exchange_loss", (0.0, 0.3)),), 2)
    res = run_sweep(spec, out, InProcess(), progress=False)
    assert res.ran == 0 and res.reused == 8 and len(res.plots) == 5
    assert (out / "runs.csv").read_bytes() == before
    lines = curves("channel.exchange_loss", res.records)
    assert list(lines) == ["mission = calm", "mission = rough"]
    assert all(sorted(at) == [0.0, 0.3] and all(len(v) == 2 for v in at.values())
               for at in lines.values())
    # a tuple of one file is that file alone: no mission key, the ids of a one-file sweep
    one = SweepSpec((two_missions[0],), spec.params, 1)
    assert [p.run_id for p in one.points()] == [p.run_id for p in SweepSpec(
        two_missions[0], spec.params, 1).points()] == [
        "channel.exchange_loss=0.0__seed=1", "channel.exchange_loss=0.3__seed=1"]


def test_a_run_of_a_two_mission_sweep_reproduces_alone(mission_sweep, tmp_path):
    # rough, exchange_loss 0.3, seed 2
    assert_reproduces_alone(mission_sweep[0] / "runs" / MISSION_IDS[-1], tmp_path)


def test_two_mission_files_with_the_same_stem_are_refused(two_missions, mission_file,
                                                          tmp_path, capsys):
    other = mission_file(SHORT, extends="paper_lawnmower_improved.toml", name="calm.toml")
    out = tmp_path / "sweep"
    assert main(["sweep", str(two_missions[0]), str(other), *LOSS, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"MISSION {two_missions[0]} and {other}: both are named 'calm'" in err, err
    assert not out.exists()


@pytest.mark.parametrize("key, message", [
    ("path.lawnmower.leg_length=100.0,120.0",
     "--set path.lawnmower.leg_length: {line}: has no key path.lawnmower.leg_length (it does "
     "not use path.lawnmower, which {calm} does)"),
    ("formation.dd=1.0", "--set formation.dd: {calm}: formation has no key 'dd'"),
])
def test_a_key_missing_from_one_mission_is_refused_naming_it(key, message, two_missions,
                                                            mission_file, tmp_path, capsys):
    line = mission_file('name = "line"\n[path]\nsegments = [{type = "line", start = [0.0, '
                        '0.0], end = [150.0, 0.0]}]\n', name="line.toml")
    out = tmp_path / "sweep"
    assert main(["sweep", str(two_missions[0]), str(line), "--seeds", "1", "--set", key,
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message.format(line=line, calm=two_missions[0]) in err, err
    assert not out.exists()


# ------------------------------------------------------------------ flags, before any run
@pytest.mark.parametrize("extra, message", [
    (["--seeds", "0"], "argument --seeds: must be a whole number >= 1, got '0'"),
    (["--seeds", "2", "--set", "formation.d"], "argument --set: 'formation.d': expected KEY="),
    (["--seeds", "2", "--set", "formation.d=[1]"], "argument --set: '[1]' is not a TOML scalar"),
    (["--seeds", "2", "--set", "formation.dd=1.0"],
     "--set formation.dd: formation has no key 'dd' (it has d, speed)"),
    (["--seeds", "2", "--set", "channel=1.0"], "--set channel: is a table"),
    (["--seeds", "2", "--set", "follower.core.formation.kpp=1.0"],
     "--set follower.core.formation.kpp: follower.core.formation has no key 'kpp'"),
    (["--seeds", "2", "--set", "seed=1,2"], "--set seed: the seeds are 1..N of --seeds"),
    (["--seeds", "2", "--workers", "0"], "argument --workers: must be a whole number >= 1"),
    (["--seeds", "2", "--scheduler", "localhost:8786"],
     "argument --scheduler: must be a Dask scheduler address tcp://HOST:PORT"),
    (["--seeds", "2", "--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"],
     "argument --scheduler: not allowed with argument --workers"),
])
def test_bad_flags_exit_2_naming_the_flag_before_any_run(extra, message, short_mission, tmp_path,
                                                         capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", str(short_mission), "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert not out.exists()


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_bad_mission_and_unreachable_scheduler_exit_2(mission_file, short_mission, tmp_path,
                                                      medusa_sitl):
    bad = mission_file(SHORT + "[formation]\nd = 0.0\n", extends="paper_lawnmower_improved.toml")
    p = medusa_sitl("sweep", bad, "--seeds", "1", "--out", tmp_path / "a", timeout=60)
    assert p.returncode == 2 and f"{bad}: formation.d: " in p.stderr, p.stderr
    assert not (tmp_path / "a").exists()
    # nothing listens there (a free port found just now); the connect timeout is shortened
    address = f"tcp://127.0.0.1:{_free_tcp_port()}"
    env = {**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"}
    p = subprocess.run([sys.executable, "-m", "sitl.cli", "sweep", str(short_mission),
                        "--seeds", "1", "--out", str(tmp_path / "b"), "--scheduler", address],
                       capture_output=True, text=True, timeout=120, env=env)
    assert p.returncode == 2, p.stdout + p.stderr
    assert f"--scheduler {address}: cannot connect" in p.stderr
    assert "Traceback" not in p.stderr and not (tmp_path / "b").exists()


def test_sweep_help_imports_nothing_heavy():
    code = ("import json, sys\nfrom sitl.cli import main\nrc = main(['sweep', '--help'])\n"
            "print(rc, json.dumps([m for m in ('numpy', 'pydantic', 'matplotlib', 'dask', "
            "'distributed') if m in sys.modules]))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    rc, loaded = p.stdout.strip().splitlines()[-1].split(" ", 1)
    assert int(rc) == 0 and json.loads(loaded) == [], p.stdout + p.stderr
    assert "--scheduler" in p.stdout and "--seeds" in p.stdout
