"""The multi-process SITL survives its processes: process faults from the mission (kill,
stall, world_freeze), unplanned deaths, signals to the orchestrator, clock and channel
faults in ``medusa-sitl run``; plus the pure pieces (fault plan, line protocol, tables).

Real subprocesses and UDP on loopback only; each run takes a free port block
(``tests/conftest.py``). Short missions (the improved paper mission on one 60 m or 120 m
leg) and short ``[sitl]`` timeouts keep every test well under a minute of wall time.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from conftest import VEHICLES, free_port_base, free_udp_port, medusa_sitl_argv, short_mission

from sitl.faults import Fault
from sitl.mission import SitlSection, daemon_link_timeout
from sitl.multiprocess import protocol
from sitl.multiprocess.children import describe_exit, process_state
from sitl.multiprocess.fault_plan import Action, FaultPlan
from sitl.multiprocess.run import merged_modes
from sitl.multiprocess.tables import CsvAppender, read_modes, read_table
from sitl.results.metrics import true_errors
from sitl.simulate import simulate_mission
from sitl.world import TRUTH_COLUMNS

SHORT = short_mission("short_faults")  # ends at about 121 s
LONG = SHORT.replace("leg_length = 60.0", "leg_length = 120.0").replace(
    "duration = 150.0", "duration = 300.0")  # ends at about 241 s
QUICK = """
[sitl]
answer_timeout = 4.0
watchdog_timeout = 4.0
"""  # shorter bounds than the field defaults (10 s), to keep the tests short
STOP_BOUND = 10.0  # [s, wall] the target: named and stopped within 10 s of the timeout
D = 13.0  # formation side of the paper mission [m]


# ------------------------------------------------------------------ helpers
def run_argv(mission: Path, out: Path, base: int, *extra: str) -> list[str]:
    return [*medusa_sitl_argv(), "run", str(mission), "--out", str(out), "--port-base",
            str(base), "--gcs-port", str(free_udp_port()), "--vehicles", str(VEHICLES),
            "--no-figures", "--quiet", *extra]


def sitl_run(mission: Path, out: Path, base: int, timeout: float = 120
             ) -> subprocess.CompletedProcess[str]:
    return subprocess.run(run_argv(mission, out, base), capture_output=True, text=True,
                          timeout=timeout)


def faults_json(out: Path) -> dict:
    return json.loads((out / "faults.json").read_text())


def events(out: Path, what: str) -> list[dict]:
    return [e for e in faults_json(out)["events"] if e["what"] == what]


def truth(out: Path) -> np.ndarray:
    return read_table(out / "truth.csv", TRUTH_COLUMNS)


def run_processes(base: int) -> list[int]:
    """Pids of live processes started for the run on port base ``base`` (the world and the
    daemons carry ``--port-base B`` on their command line)."""
    needle = f"--port-base\0{base}\0".encode()
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if needle in (d / "cmdline").read_bytes() and process_state(int(d.name)) != "Z":
                pids.append(int(d.name))
        except OSError:
            continue
    return pids


def ports_free(base: int) -> bool:
    """Every port a run on ``base`` binds can be bound again (UDP, loopback)."""
    for port in [base + 2, base + 3] + [base + 10 * i + k for i in (1, 2, 3) for k in (0, 1, 3)]:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        finally:
            s.close()
    return True


def assert_nothing_left(out: Path, base: int) -> None:
    """No process of the run alive (by command line, and every pid it ever started), and
    every port free."""
    assert run_processes(base) == []
    pids = [e["pid"] for e in faults_json(out)["events"] if "pid" in e]
    assert len(pids) >= 4  # the world and three daemons at least
    assert [p for p in pids if process_state(p) not in (None, "Z")] == []
    assert ports_free(base)


def process_of(base: int, *marks: bytes) -> int:
    """The pid of the run's process (on port base ``base``) whose command line holds every
    one of ``marks``, once it is up."""
    for _ in range(200):
        for pid in run_processes(base):
            with contextlib.suppress(OSError):
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
                if all(m in cmd for m in marks):
                    return pid
        time.sleep(0.1)
    raise AssertionError(f"no process {marks} on port base {base}")


def daemon_pid(base: int, name: str) -> int:
    """The pid of vehicle ``name``'s daemon of the run on ``base``."""
    return process_of(base, b"medusa_onboard.daemon", f"{name}.toml".encode())


def wait_for_progress(out: Path, t: float, timeout: float = 60.0) -> None:
    """Until the world's truth.csv reaches simulated time ``t`` [s] (it is appended as the
    run goes)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        tr = truth(out)
        if len(tr) and tr["t"][-1] >= t:
            return
        time.sleep(0.2)
    raise AssertionError(f"the run did not reach t = {t} s")


@pytest.fixture(scope="module")
def missions(mission_file: Callable[..., Path]) -> Callable[[str], Path]:
    """``missions(extra)``: SHORT (or LONG, with ``extra`` starting with "LONG") plus the
    TOML text ``extra``."""

    def make(extra: str) -> Path:
        base, text = (LONG, extra[4:]) if extra.startswith("LONG") else (SHORT, extra)
        return mission_file(base + text, extends="paper_lawnmower_improved.toml",
                            name="faults.toml")

    return make


@pytest.fixture(scope="module")
def baseline(missions, tmp_path_factory) -> Path:
    """The short mission without faults: the reference of lockstep's determinism."""
    out = tmp_path_factory.mktemp("baseline")
    p = sitl_run(missions(""), out, free_port_base())
    assert p.returncode == 0, p.stdout + p.stderr
    return out


# ------------------------------------------------------------------ kill and restart
KILL_AT, RESTART_AT = 80.0, 90.0
REJOIN_BOUND = 2.0  # [m] the target: within 2 m of the formation 90 s after the restart


def test_follower_killed_and_restarted_rejoins_the_formation(missions, tmp_path, port_base):
    """SIGKILL of the follower's daemon at 80 s, restart at 90 s: the run completes, the
    truth is continuous through it, the follower drifts meanwhile (zero thrust: it slows
    down) and, its core fresh, re-acquires from ranges alone. The bound is the target's
    2 m from restart + 90 s to the end; measured 0.12 m (|eps|) and 0.16 m (|delta|) on
    this mission, the same as without the fault (the unfaulted run's worst after settling
    is 0.12 / 0.16 m), so 2 m leaves room for another seed without hiding a lost follower
    (which is tens of metres away within a minute)."""
    out = tmp_path / "run"
    mission = missions(f"""LONG
[[faults]]
kind = "kill"
target = 1
start = {KILL_AT}
end = {RESTART_AT}
""")
    p = sitl_run(mission, out, port_base)
    assert p.returncode in (0, 1), p.stdout + p.stderr  # the criteria decide, not a process
    tr = truth(out)
    assert tr["t"][-1] > 230.0
    assert np.allclose(np.diff(tr["t"]), 0.1, atol=1e-6)  # no frame missing: continuous
    drift = (tr["t"] > KILL_AT + 5) & (tr["t"] < RESTART_AT)
    assert tr["u1"][drift].max() < 0.4  # 0.5 m/s before the kill: no thrust, it slows
    eps, delta = true_errors(tr, D)
    after = tr["t"] >= RESTART_AT + 90.0
    assert np.abs(eps[after]).max() < REJOIN_BOUND and np.abs(delta[after]).max() < REJOIN_BOUND
    kill, = events(out, "kill")
    restart, = events(out, "restart")
    answered, = events(out, "answered after restart")
    assert kill["process"] == "follower (sysid 1)" and kill["exit_code"] == -9
    assert kill["t"] == KILL_AT and restart["t"] == answered["t"] == RESTART_AT
    assert faults_json(out)["failure"] is None
    world = json.loads((out / "world.json").read_text())
    assert [(f["what"], f["t"]) for f in world["faults"]] == [
        ("kill", KILL_AT), ("restart", RESTART_AT), ("up", RESTART_AT)]
    # the logs are complete: both incarnations in the follower's log, estimates after it
    starts = [json.loads(line) for line in (out / "logs" / "follower.log").read_text()
              .splitlines() if '"event": "start"' in line]
    assert len(starts) == 2
    est = np.genfromtxt(out / "estimates.csv", delimiter=",", names=True)
    assert est["t"].min() < KILL_AT - 10 and est["t"].max() > 230.0
    assert not ((est["t"] > KILL_AT + 1) & (est["t"] < RESTART_AT)).any()  # it was dead
    assert_nothing_left(out, port_base)


def test_follower_killed_for_good_drifts_to_the_end(missions, tmp_path, port_base):
    """A kill without end: the run goes on to the end of the mission with the follower
    drifting (zero thrust: its speed decays, the formation is lost); the leaders, hearing
    no ping of it, pause on their path."""
    out = tmp_path / "run"
    p = sitl_run(missions("""
[[faults]]
kind = "kill"
target = 1
start = 60.0
"""), out, port_base)
    assert p.returncode == 1, p.stdout + p.stderr  # it ran to the end and failed its criteria
    tr = truth(out)
    assert tr["t"][-1] > 115.0
    assert tr["u1"][-1] < 0.1 < 0.45 < tr["u1"][tr["t"] < 60.0][-1]
    eps, _ = true_errors(tr, D)
    assert eps[-1] > 5.0  # the leaders went on without it, then paused
    paused = [line for line in (out / "modes.csv").read_text().splitlines()
              if ",paused,no ping from the follower" in line]
    assert {line.split(",")[1] for line in paused} == {"2", "3"}
    world = json.loads((out / "world.json").read_text())
    assert world["down_at_end"] == [1] and world["status"] == 0
    assert faults_json(out)["exit_codes"]["follower"] == -9
    assert_nothing_left(out, port_base)


# ------------------------------------------------------------------ stalls and freezes
def test_brief_stall_and_brief_world_freeze_change_nothing(missions, baseline, tmp_path,
                                                           port_base):
    """A follower stalled 2 s (< answer_timeout) and the world frozen 2 s (< watchdog):
    lockstep waits, the run completes with the same ground truth, byte for byte."""
    out = tmp_path / "run"
    p = sitl_run(missions(QUICK + """
[[faults]]
kind = "stall"
target = 1
start = 40.0
end = 42.0
[[faults]]
kind = "world_freeze"
start = 70.0
end = 72.0
"""), out, port_base)
    assert p.returncode == 0, p.stdout + p.stderr
    assert (out / "truth.csv").read_text() == (baseline / "truth.csv").read_text()
    stall, = events(out, "stall")
    cont, = events(out, "continue")
    assert stall["t"] == 40.0 and 1.9 < cont["wall"] - stall["wall"] < 3.0
    assert [e["t"] for e in events(out, "world_freeze")] == [70.0]
    assert_nothing_left(out, port_base)


def test_long_stall_is_named_and_the_run_stopped(missions, tmp_path, port_base):
    """leader2 stalled 60 s with answer_timeout 4 s: the world names it at the timeout,
    the orchestrator reports what became of the process and stops everything within
    10 s, and nothing is left behind."""
    out = tmp_path / "run"
    t0 = time.monotonic()
    p = sitl_run(missions(QUICK + """
[[faults]]
kind = "stall"
target = 2
start = 30.0
end = 90.0
"""), out, port_base)
    wall = time.monotonic() - t0
    assert p.returncode == 4, p.stdout + p.stderr
    assert ("leader2 (sysid 2) stalled: stopped by a signal, no answer for 4.0 s at "
            "t = 30.0 s") in p.stderr
    stall, = events(out, "stall")
    failure, = events(out, "failure")
    stopped, = events(out, "stopped")
    assert 4.0 <= failure["wall"] - stall["wall"] < 4.0 + STOP_BOUND
    assert stopped["wall"] - stall["wall"] < 4.0 + STOP_BOUND
    assert wall < 60.0
    assert truth(out)["t"][-1] == pytest.approx(29.9)  # what was collected is written
    assert json.loads((out / "metrics.json").read_text())["failure"].startswith("leader2")
    assert_nothing_left(out, port_base)


def test_frozen_world_is_named_by_the_watchdog(missions, tmp_path, port_base):
    """The world frozen for good at 30 s: the watchdog names it after watchdog_timeout
    (4 s) and every child is stopped within 10 s of that."""
    out = tmp_path / "run"
    p = sitl_run(missions(QUICK + """
[[faults]]
kind = "world_freeze"
start = 30.0
"""), out, port_base)
    assert p.returncode == 4, p.stdout + p.stderr
    assert "world frozen at t = 30.0 s: no progress for 4." in p.stderr
    freeze, = events(out, "world_freeze")
    failure, = events(out, "failure")
    stopped, = events(out, "stopped")
    assert 4.0 <= failure["wall"] - freeze["wall"] < 4.0 + 1.0
    assert stopped["wall"] - failure["wall"] < STOP_BOUND
    assert faults_json(out)["exit_codes"]["world"] == 143  # it wrote world.json on SIGTERM
    assert json.loads((out / "world.json").read_text())["stopped"] == "SIGTERM"
    assert_nothing_left(out, port_base)


# ------------------------------------------------------------------ signals and deaths
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_to_the_orchestrator_stops_every_child(sig, missions, tmp_path, port_base):
    out = tmp_path / "run"
    proc = subprocess.Popen(run_argv(missions(""), out, port_base), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        wait_for_progress(out, 20.0)
        os.kill(proc.pid, sig)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + sig, stdout + stderr
    assert f"interrupted by {signal.Signals(sig).name}" in stderr
    tr = np.genfromtxt(out / "truth.csv", delimiter=",", names=True)
    assert tr["t"][-1] >= 20.0  # what was collected is written
    assert (out / "metrics.json").exists() and (out / "estimates.csv").exists()
    codes = faults_json(out)["exit_codes"]
    assert codes["follower"] == codes["leader2"] == codes["leader3"] == 0  # stopped cleanly
    assert_nothing_left(out, port_base)


def test_unplanned_death_ends_the_run_naming_the_daemon(missions, tmp_path, port_base):
    out = tmp_path / "run"
    proc = subprocess.Popen(run_argv(missions(""), out, port_base), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        wait_for_progress(out, 20.0)
        os.killpg(daemon_pid(port_base, "leader3"), signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 4, stdout + stderr
    assert "leader3 (sysid 3) died: exit code -9 (SIGKILL) at t = " in stderr
    assert faults_json(out)["exit_codes"]["leader3"] == -9
    assert_nothing_left(out, port_base)


def test_unplanned_death_with_restart_on_death_is_restarted(missions, tmp_path, port_base):
    out = tmp_path / "run"
    proc = subprocess.Popen(run_argv(missions("""
[sitl]
restart_on_death = true
restart_delay = 5.0
"""), out, port_base), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for_progress(out, 20.0)
        first = daemon_pid(port_base, "follower")
        os.killpg(first, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode in (0, 1), stdout + stderr
    died, = events(out, "died")
    assert died["pid"] == first and died["exit_code"] == -9
    assert len(events(out, "restart")) == len(events(out, "answered after restart")) == 1
    world = json.loads((out / "world.json").read_text())["faults"]
    (d,), (r,) = ([f for f in world if f["what"] == w] for w in ("died", "up"))
    assert r["t"] - d["t"] == pytest.approx(5.0, abs=0.11)  # restart_delay of mission time
    assert truth(out)["t"][-1] > 115.0  # the run went on to the end
    assert_nothing_left(out, port_base)


def test_sigkilled_world_is_named_and_its_truth_is_readable(missions, tmp_path, port_base):
    """A world killed outright writes no world.json: the run ends naming it, and its
    truth.csv (appended as it went, whole rows) is read by numpy and scored."""
    out = tmp_path / "run"
    proc = subprocess.Popen(run_argv(missions(""), out, port_base), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        wait_for_progress(out, 70.0)
        os.killpg(process_of(port_base, b"sitl.multiprocess.world_process"), signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 4, stdout + stderr
    assert "world exited with code -9 (SIGKILL)" in stderr
    assert not (out / "world.json").exists()
    tr = np.genfromtxt(out / "truth.csv", delimiter=",", names=True)
    assert tr["t"][-1] >= 70.0 and np.allclose(np.diff(tr["t"]), 0.1, atol=1e-6)
    m = json.loads((out / "metrics.json").read_text())
    assert m["sim_seconds"] >= 70.0 and m["eps_rms"] < 0.3  # scored past the settle time
    assert math.isnan(m["ranges_requested"])  # the world's counters died with it
    assert_nothing_left(out, port_base)


# ------------------------------------------------------------------ clock and channel
def test_loss_burst_in_run_agrees_with_simulate(missions, tmp_path, port_base):
    """Channel faults act in the world, the same in both shells: 30 s of lost frames cost
    the same ranges and move the metrics by the HIL link's float32 rounding only (the
    tolerances of tests/test_sitl_run.py)."""
    mission = missions("""
[[faults]]
kind = "loss_burst"
start = 40.0
end = 70.0
""")
    out = tmp_path / "run"
    p = sitl_run(mission, out, port_base)
    assert p.returncode == 0, p.stdout + p.stderr
    run = json.loads((out / "metrics.json").read_text())
    sim = simulate_mission(str(mission)).metrics
    assert sim["ranges_ok"] < 50  # of 61 without the burst: it did lose ranges
    assert abs(run["ranges_ok"] - sim["ranges_ok"]) <= 1
    for key, tol in {"eps_rms": 0.005, "delta_p95": 0.06, "delta_max": 0.15}.items():
        assert abs(run[key] - sim[key]) < tol, (key, run[key], sim[key])


def test_clock_jump_in_run_moves_the_vehicles_clock_only(missions, tmp_path, port_base):
    """The follower's clock steps 30 s ahead at 40 s: its logs carry its clock (the
    estimates' time jumps by 30 s), lockstep goes on (stamps and acoustic times carry the
    offset) and so does ranging, to the end of the mission."""
    out = tmp_path / "run"
    p = sitl_run(missions("""
[[faults]]
kind = "clock_jump"
target = 1
start = 40.0
clock_offset = 30.0
"""), out, port_base)
    assert p.returncode in (0, 1), p.stdout + p.stderr
    est = np.genfromtxt(out / "estimates.csv", delimiter=",", names=True)
    jumps = np.diff(est["t"])
    k = int(np.argmax(jumps))
    assert est["t"][k] == pytest.approx(39.9) and jumps[k] == pytest.approx(30.1)
    assert truth(out)["t"][-1] > 115.0
    r = np.genfromtxt(out / "ranges.csv", delimiter=",", names=True)
    assert (r["t"] > 40.0 + 30.0 + 40.0).sum() >= 10  # ranges all along after the jump
    assert json.loads((out / "world.json").read_text())["late_transmissions"] == 0


# ------------------------------------------------------------------ the pure pieces
def test_fault_plan_orders_kills_restarts_and_deaths():
    plan = FaultPlan([
        Fault(kind="kill", target=1, start=300.0, end=310.0),
        Fault(kind="stall", target=2, start=100.0, end=130.0),
        Fault(kind="world_freeze", start=500.0),
        Fault(kind="loss_burst", start=50.0, end=60.0),  # not a process fault
    ])
    assert plan.due(99.9) == []
    assert plan.due(100.0) == [Action("stall", 2, 30.0)]
    assert plan.due(305.0) == [Action("kill", 1)] and plan.down == {1}
    assert plan.due(310.0) == [Action("restart", 1)] and plan.down == set()
    plan.died(3, 400.0, restart_delay=5.0)
    assert plan.down == {3} and plan.due(404.9) == []
    assert plan.due(405.0) == [Action("restart", 3)]
    assert plan.due(1e9) == [Action("world_freeze", None, math.inf)]
    plan.died(2, 600.0, restart_delay=None)
    assert plan.down == {2} and plan.pending() == []


def test_fault_plan_drops_what_no_longer_applies():
    plan = FaultPlan([Fault(kind="kill", target=1, start=10.0, end=20.0),
                      Fault(kind="stall", target=1, start=15.0, end=16.0)])
    plan.died(1, 5.0, restart_delay=2.0)  # dead before the kill, restarted at 7 s
    assert plan.due(7.0) == [Action("restart", 1)]
    plan.died(1, 8.0, restart_delay=None)  # dead again, for good
    assert plan.due(30.0) == []  # no kill of the dead, no stall of it, no restart: not killed


@pytest.mark.parametrize("line", [
    protocol.progress(12.3), protocol.alive(4.0), protocol.done(120.9),
    protocol.fault("kill", 300.0, 1), protocol.fault("restart", 310.0, 1),
    protocol.fault("stall", 100.0, 2, 30.0), protocol.fault("world_freeze", 50.0, None, math.inf),
    protocol.up(1, 2.5, 310.0), protocol.stalled(2, 10.0, 300.0), protocol.nostart(1, 30.0, 5.0),
    protocol.died(3, -9), "ready", "ok",
])
def test_protocol_lines_parse_back(line):
    m = protocol.parse(line)
    assert m is not None and m.word == line.split()[0]
    numbers = [float(x) for x in line.split() if x.replace(".", "").lstrip("-").isdigit()
               or x == "inf"]
    parsed = [v for v in (m.sysid or None, m.wall, m.t) if v is not None and not math.isnan(v)]
    assert sorted(parsed) == sorted(numbers)


@pytest.mark.parametrize("junk", ["", "fault kill", "fault kill x 3", "t", "stalled 1 2",
                                  "hello world", "fault teleport 1 2"])
def test_protocol_ignores_what_is_not_a_line_of_it(junk):
    assert protocol.parse(junk) is None


def test_appended_table_reads_back_after_a_torn_line(tmp_path):
    path = tmp_path / "truth.csv"
    w = CsvAppender(path, ["t", "x"], period=0.0)
    for k in range(5):
        w.append((k * 0.1, k * 1.5))
    w.close()
    assert np.genfromtxt(path, delimiter=",", names=True)["x"].tolist() == [0, 1.5, 3, 4.5, 6]
    with path.open("a") as f:
        f.write("0.5,7.5\n0.6,9\nt,x\n0.7,1e5\n0.8,12")  # a header again, a torn last line
    tab = read_table(path, ["t", "x", "y"])
    assert tab["x"].tolist() == [0, 1.5, 3, 4.5, 6, 7.5, 9, 1e5]
    assert np.isnan(tab["y"]).all()
    assert len(read_table(tmp_path / "none.csv", ["t"])) == 0


def test_modes_read_back_skipping_what_is_malformed(tmp_path):
    path = tmp_path / "follower.modes.csv"
    path.write_text('t,sysid,mode,reason\n0,1,waiting,initial mode\n'
                    '12.5,1,in_formation,"ranges, both leaders"\nbad,row\n13,1,lo')
    assert read_modes(path) == [(0.0, 1, "waiting", "initial mode"),
                                (12.5, 1, "in_formation", "ranges, both leaders")]
    assert read_modes(tmp_path / "absent.csv") == []


def test_collect_merges_the_daemons_modes_in_time_order(tmp_path):
    """modes.csv of a run: the daemons' NAME.modes.csv (absent ones skipped) by time."""
    (tmp_path / "follower.modes.csv").write_text(
        "t,sysid,mode,reason\n0,1,waiting,initial mode\n30.5,1,in_formation,converged\n")
    (tmp_path / "leader3.modes.csv").write_text("t,sysid,mode,reason\n0,3,leading,initial\n"
                                                "30.5,3,done,path end\n")
    assert merged_modes(tmp_path, ["follower", "leader2", "leader3"]) == [
        (0.0, 1, "waiting", "initial mode"), (0.0, 3, "leading", "initial"),
        (30.5, 1, "in_formation", "converged"), (30.5, 3, "done", "path end")]
    assert merged_modes(tmp_path / "nowhere", ["follower"]) == []


def test_daemon_link_timeout_exceeds_the_worlds_bounds():
    s = SitlSection()
    assert (s.answer_timeout, s.watchdog_timeout, s.startup_timeout) == (10.0, 10.0, 30.0)
    assert not s.restart_on_death and s.restart_delay == 5.0
    lt = daemon_link_timeout(s)
    assert lt > s.answer_timeout + s.watchdog_timeout and lt > s.startup_timeout
    assert describe_exit(-9) == "-9 (SIGKILL)" and describe_exit(4) == "4"
    assert process_state(os.getpid()) in ("R", "S") and process_state(2 ** 22 + 1) is None


def test_daemon_link_timeout_flag_is_checked_before_anything_runs(tmp_path):
    cfg = VEHICLES / "follower.toml"
    for bad in ("0", "-1", "nan", "1e9"):
        p = subprocess.run([sys.executable, "-m", "medusa_onboard.daemon", "--config",
                            str(cfg), "--link-timeout", bad, "--log-dir", str(tmp_path / "l")],
                           capture_output=True, text=True, timeout=60)
        assert p.returncode == 2 and "--link-timeout: must be > 0 and <= 3600 s" in p.stderr
        assert not (tmp_path / "l").exists()
