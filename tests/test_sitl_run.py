"""Acceptance tests of the multi-process SITL (``medusa-sitl run``): real subprocesses,
real UDP sockets on loopback, lockstep with the world. Every run takes a free port block
and a free GCS port (``tests/conftest.py``), so runs never collide."""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import tomllib
from collections.abc import Callable, Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import IO

import pytest
from conftest import (
    MISSIONS,
    VEHICLES,
    free_port_base,
    free_udp_port,
    medusa_sitl_argv,
    short_mission,
)

from sitl.cli import main
from sitl.simulate import simulate_mission

IMPROVED = MISSIONS / "paper_lawnmower_improved.toml"
SHORT = short_mission("short_sitl")
SEED = "3"
PAUSE = 0.5  # [s, wall] each SIGSTOP of the follower's daemon


def run_argv(mission: Path, out: Path, base: int, gcs: int, *extra: str) -> list[str]:
    return [*medusa_sitl_argv(), "run", str(mission), "--out", str(out), "--seed", SEED,
            "--port-base", str(base), "--gcs-port", str(gcs), "--vehicles", str(VEHICLES),
            "--no-figures", *extra]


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


def _daemon_pid(config: str, base: int) -> int | None:
    p = subprocess.run(["pgrep", "-f", f"medusa_onboard.daemon --config .*{config}.*"
                        f"--port-base {base}"], capture_output=True, text=True)
    pids = [int(x) for x in p.stdout.split()]
    return pids[0] if pids else None


PROGRESS = re.compile(r"\| (\d+)/(\d+) sim s")


def progress_times(stderr: IO[str]) -> Iterator[float]:
    """Simulated times [s] shown by the progress bar of a running ``medusa-sitl`` (the
    world's own progress report), as the bar is redrawn."""
    for line in stderr:  # text mode: each "\r" of a redraw ends a line
        m = PROGRESS.search(line)
        if m:
            yield float(m.group(1))


@pytest.fixture(scope="module")
def short_mission(mission_file: Callable[..., Path]) -> Path:
    return mission_file(SHORT, extends="paper_lawnmower_improved.toml", name="short.toml")


@pytest.fixture(scope="module")
def short_run(short_mission: Path, tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """One lockstep run of the short mission, with its progress bar (no --quiet)."""
    out = tmp_path_factory.mktemp("short_run")
    base = free_port_base()
    p = subprocess.run(run_argv(short_mission, out, base, free_udp_port()), capture_output=True,
                       text=True, timeout=300)
    assert p.returncode in (0, 1), p.stdout + p.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    return SimpleNamespace(proc=p, out=out, base=base, metrics=metrics)


def test_progress_bar_reaches_100_percent_when_the_mission_ends_early(short_run):
    t_end = short_run.metrics["sim_seconds"]
    assert t_end < 150.0 - 10.0  # the leaders reached the end of the path before duration
    last = short_run.proc.stderr.split("\r")[-1]
    assert "100%" in last and f"{round(t_end)}/{round(t_end)} sim s" in last, last


def test_lockstep_run_is_deterministic_under_load_and_mid_run_pauses(
        short_run, short_mission, tmp_path, port_base, udp_port):
    """The same run again with the machine loaded by two busy processes and the follower's
    daemon stopped (SIGSTOP) three times mid-run, as in a debugger: lockstep makes the
    ground truth identical, byte for byte."""
    out = tmp_path / "b"
    hogs = [hog(120) for _ in range(2)]
    paused_at: list[float] = []  # the world's simulated time [s] at each pause
    try:
        proc = subprocess.Popen(run_argv(short_mission, out, port_base, udp_port()),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            for t in progress_times(proc.stderr):
                if len(paused_at) < 3 and t >= 20.0 * (len(paused_at) + 1):
                    pid = _daemon_pid("follower.toml", port_base)
                    assert pid is not None
                    os.kill(pid, signal.SIGSTOP)
                    time.sleep(PAUSE)
                    os.kill(pid, signal.SIGCONT)
                    paused_at.append(t)
            stdout = proc.stdout.read()
            proc.wait(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
    finally:
        for h in hogs:
            h.kill()
    assert proc.returncode == short_run.proc.returncode, stdout
    t_end = json.loads((out / "metrics.json").read_text())["sim_seconds"]
    assert len(paused_at) == 3 and all(0.0 < t < t_end - 10.0 for t in paused_at), paused_at
    # the world saw it: the follower's answer came at least one pause late
    world = json.loads((out / "world.json").read_text())
    assert world["answer_period"]["1"]["jitter_max_ms"] > 1e3 * PAUSE - 100.0
    ta = (short_run.out / "truth.csv").read_text()
    assert len(ta.splitlines()) > 1000
    assert (out / "truth.csv").read_text() == ta
    assert ports_free(short_run.base) and ports_free(port_base)
    assert _daemon_pid("follower.toml", port_base) is None  # no orphans


def test_run_folder_alone_reproduces_the_run(short_run, tmp_path, port_base, udp_port):
    """The run folder's mission.toml (the extends chain merged, --seed written out), run
    from a folder holding only it, gives the same ground truth."""
    alone = tmp_path / "elsewhere" / "mission.toml"
    alone.parent.mkdir()
    shutil.copy(short_run.out / "mission.toml", alone)
    assert "extends" not in tomllib.loads(alone.read_text())
    argv = run_argv(alone, tmp_path / "c", port_base, udp_port(), "--quiet")
    argv.remove("--seed")
    argv.remove(SEED)
    p = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert p.returncode == short_run.proc.returncode, p.stdout + p.stderr
    assert (tmp_path / "c" / "truth.csv").read_text() == (short_run.out / "truth.csv").read_text()
    assert json.loads((tmp_path / "c" / "metrics.json").read_text())["seed"] == int(SEED)


def test_two_runs_at_once_on_other_ports_both_succeed_and_telemetry_goes_to_each_gcs_port(
        short_mission, tmp_path, udp_port):
    bases = [free_port_base()]
    while (b := free_port_base()) == bases[0]:
        pass
    bases.append(b)
    gcs = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in bases]
    received: list[list[bytes]] = [[], []]
    stop = threading.Event()

    def listen(s: socket.socket, into: list[bytes]) -> None:
        s.settimeout(0.2)
        while not stop.is_set():
            with contextlib.suppress(TimeoutError):
                into.append(s.recv(65535))

    threads = []
    for s, into in zip(gcs, received, strict=True):
        s.bind(("127.0.0.1", udp_port()))
        threads.append(threading.Thread(target=listen, args=(s, into), daemon=True))
        threads[-1].start()
    try:
        procs = [subprocess.Popen(run_argv(short_mission, tmp_path / f"r{k}", base,
                                           s.getsockname()[1], "--quiet"),
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
                 for k, (base, s) in enumerate(zip(bases, gcs, strict=True))]
        outputs = [p.communicate(timeout=300)[0] for p in procs]
    finally:
        stop.set()
        for t in threads:
            t.join()
        for s in gcs:
            s.close()
    for p, text in zip(procs, outputs, strict=True):
        assert p.returncode in (0, 1) and "real time" in text, text
    truths = [(tmp_path / f"r{k}" / "truth.csv").read_text() for k in (0, 1)]
    assert truths[0] == truths[1]
    for frames in received:  # MAVLink 2 telemetry (0xFD) from all three vehicles' daemons
        assert {f[5] for f in frames if f[:1] == b"\xfd"} == {1, 2, 3}


@pytest.mark.parametrize("flags, blamed", [
    (["--speed", "0"], "argument --speed"),
    (["--speed", "-1"], "argument --speed"),
    (["--port-base", "99999"], "argument --port-base"),
    (["--port-base", "80"], "--port-base 80: "),
    (["--port-base", "65500"], "--port-base 65500: "),
    (["--gcs-port", "0"], "argument --gcs-port"),
    (["--gcs-port", "BASE+11"], "--gcs-port BASE+11: is one of the run's own ports"),
    (["--vehicles", "NOWHERE"], "--vehicles: NOWHERE/follower.toml: vehicle config not found"),
    (["--seed", "-3"], "argument --seed"),
])
def test_bad_run_flags_exit_2_naming_the_flag_before_any_process_starts(
        flags, blamed, tmp_path, capsys, port_base):
    base = port_base  # free, in case a check let the run start
    subst = {"BASE+11": str(base + 11), "NOWHERE": str(tmp_path / "nowhere")}
    flags = [subst.get(f, f) for f in flags]
    for k, v in subst.items():
        blamed = blamed.replace(k, v)
    argv = ["run", str(IMPROVED), "--out", str(tmp_path / "o"), *flags]
    if "--port-base" not in flags:
        argv += ["--port-base", str(base)]
    assert main(argv) == 2
    cap = capsys.readouterr()
    assert blamed in cap.err, cap.err
    assert str(IMPROVED) not in cap.err and cap.out == ""
    assert not (tmp_path / "o").exists()  # no run folder, no logs: nothing was started


def test_run_out_on_a_file_is_refused_before_any_process_starts(tmp_path, capsys, port_base):
    afile = tmp_path / "afile"
    afile.write_text("")
    assert main(["run", str(IMPROVED), "--out", str(afile), "--port-base", str(port_base)]) == 2
    assert f"--out {afile}: exists and is not a folder" in capsys.readouterr().err


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_sitl")
    p = subprocess.run([*medusa_sitl_argv(), "run", str(IMPROVED), "--out", str(out),
                        "--port-base", str(free_port_base()), "--gcs-port", str(free_udp_port()),
                        "--vehicles", str(VEHICLES), "--quiet"],
                       capture_output=True, text=True, timeout=900)
    return p, out


def test_multiprocess_paper_mission_keeps_the_papers_bound(paper_run):
    p, out = paper_run
    assert p.returncode == 0, p.stdout + p.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["delta_max"] < 4.0 and m["following"] and m["converged"]
    for f in ("truth.csv", "estimates.csv", "ranges.csv", "fig_paths.png", "fig_errors.png",
              "fig_speed_heading.png", "fig_ranges.png", "mission.toml"):
        assert (out / f).stat().st_size > 0
    logs = out / "logs"
    for name in ("follower", "leader2", "leader3"):
        assert (logs / f"{name}.tlog").stat().st_size > 0
        assert (logs / f"{name}.log").stat().st_size > 0


# run - simulate, improved paper mission, measured (metres; seed 1 is the one tested):
#   seed            1        2        3        4        5     worst
#   eps_rms    -0.0008  -0.0023  +0.0022  -0.0017  +0.0005   0.0023
#   delta_p95  -0.0030  -0.0030  -0.0126  -0.0308  -0.0160   0.031
#   delta_max  -0.0041  -0.0671  +0.0106  -0.0638  +0.0264   0.067
#   ranges_ok  0 on every seed; sim_seconds within 0.5 s (the end is seen a few frames apart)
# Lockstep makes each number exact and repeatable on one machine, but the float32 rounding
# is a perturbation whose effect depends on the trajectory: another platform's seed 1 may
# differ like another seed does. The tolerances are twice the worst of the five seeds, still
# 30x below the eps_rms of the mission itself (0.14 m) and 1/10 of the old 0.1 m bound.
AGREEMENT = {"eps_rms": 0.005, "delta_p95": 0.06, "delta_max": 0.15}


def test_run_and_simulate_agree(paper_run):
    """Same cores, same world, same frame order: the shells differ only by the HIL link's
    float32 sensor values and 1e-7 deg positions, and the radio's float32 gamma. That moves
    the scalar metrics by millimetres (measured above), not centimetres."""
    p, out = paper_run
    assert p.returncode == 0, p.stdout + p.stderr
    run = json.loads((out / "metrics.json").read_text())
    sim = simulate_mission(str(IMPROVED)).metrics
    for key, tol in AGREEMENT.items():
        assert abs(run[key] - sim[key]) < tol, (key, run[key], sim[key])
    assert abs(run["ranges_ok"] - sim["ranges_ok"]) <= 1
    assert abs(run["sim_seconds"] - sim["sim_seconds"]) <= 1.0
