"""Bad input is refused before any work, in one line naming what is wrong: non-finite
numbers in configs and flags, a UDP port already bound, the ground station's flags, the
daemon started with no arguments. Real processes and real sockets on 127.0.0.1."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import MISSIONS, VEHICLES, free_port_base, free_udp_port, medusa_sitl_argv

from medusa_onboard.common.config import ConfigError, Model, inf_fields, validate
from medusa_onboard.estimation.joint import JointConfig
from medusa_onboard.roles.follower_config import FollowerConfig
from sitl.mission import load_mission
from sitl.multiprocess.run import run_ports

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def _run(argv: list[str], timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout, cwd=ROOT)


# ------------------------------------------------------------------ non-finite numbers
@pytest.mark.parametrize(("text", "key"), [
    ("duration = inf", "duration"),
    ("[ranging]\nslot = inf", "ranging.slot"),
    ("[follower.start]\nalong = nan", "follower.start.along"),
    ("[current]\nnorth = -inf", "current.north"),
])
def test_a_non_finite_number_in_a_mission_names_file_and_key(tmp_path: Path, text: str,
                                                              key: str) -> None:
    f = tmp_path / "m.toml"
    f.write_text(f'extends = "{MISSIONS / "paper_lawnmower.toml"}"\n{text}\n')
    with pytest.raises(ConfigError) as e:
        load_mission(f)
    assert e.value.key == key and "finite" in e.value.reason
    assert e.value.file == str(f)


def test_medusa_sitl_refuses_duration_inf_before_any_work(tmp_path: Path) -> None:
    f = tmp_path / "m.toml"
    f.write_text(f'extends = "{MISSIONS / "paper_lawnmower.toml"}"\nduration = inf\n')
    out = tmp_path / "out"
    p = _run([*medusa_sitl_argv(), "simulate", str(f), "--out", str(out), "--quiet"])
    assert p.returncode == 2, p.stderr
    assert p.stderr.strip().splitlines() == [
        f"medusa-sitl: configuration error: {f}: duration: Input should be a finite number"]
    assert not out.exists()


def test_a_sweep_set_of_inf_is_refused_by_key_before_any_run_starts(tmp_path: Path) -> None:
    """A campaign records a bad combination as "could not run" (the others go on, the
    campaign's rule), found while planning, before any run starts."""
    out = tmp_path / "camp"
    p = _run([*medusa_sitl_argv(), "sweep", str(MISSIONS / "paper_lawnmower.toml"),
              "--seeds", "1", "--set", "formation.d=inf", "--out", str(out), "--workers", "1",
              "--quiet"])
    assert p.returncode == 1, p.stdout + p.stderr
    assert "0 run on this process" in p.stdout and "1 could not run" in p.stdout
    assert "formation.d: Input should be a finite number" in p.stderr
    assert "Traceback" not in p.stderr


def test_inf_stays_the_documented_never_where_the_default_is_inf() -> None:
    """The fields that accept inf are exactly those whose default is inf and the one
    that says so (joint.long_step_max), and each one's description says what inf means;
    the paper variant keeps them at inf."""
    fields = inf_fields(FollowerConfig)
    assert fields == ["stale_after", "range_filter.rate_horizon",
                      "heading_filter.rate_horizon", "joint.long_step_max",
                      "modes.abort_after_lost"]
    cfg = validate(FollowerConfig, {"stale_after": math.inf,
                                    "modes": {"abort_after_lost": math.inf}}, "f.toml")
    assert cfg.stale_after == math.inf
    with pytest.raises(ConfigError, match="stale_after"):
        validate(FollowerConfig, {"stale_after": math.nan}, "f.toml")
    with pytest.raises(ConfigError, match="reacquire_after.*finite"):
        validate(FollowerConfig, {"modes": {"reacquire_after": math.inf}}, "f.toml")
    for name, f in FollowerConfig.model_fields.items():
        if name in fields:
            assert "inf =" in (f.description or ""), name
    assert "inf =" in (JointConfig.model_fields["long_step_max"].description or "")
    assert load_mission(MISSIONS / "paper_lawnmower.toml").follower.stale_after == math.inf


def test_a_model_of_this_project_refuses_nan_in_an_unbounded_float() -> None:
    class Plain(Model):
        x: float = 0.0

    with pytest.raises(ConfigError, match="x: Input should be a finite number"):
        validate(Plain, {"x": math.nan}, "p.toml")


def test_medusa_onboard_refuses_inf_in_a_vehicle_config_naming_file_and_key(
        tmp_path: Path) -> None:
    cfg = tmp_path / "follower.toml"
    text = (VEHICLES / "follower.toml").read_text().replace("link_timeout = 5.0",
                                                            "link_timeout = inf")
    assert "link_timeout = inf" in text
    mission = (VEHICLES / "follower.toml").parent.parent / "missions" / "paper_lawnmower.toml"
    cfg.write_text(text)
    p = _run([str(BIN / "medusa-onboard"), "--config", str(cfg), "--mission", str(mission),
              "--log-dir", str(tmp_path / "logs")])
    assert p.returncode == 2, p.stderr
    assert p.stderr.strip() == (f"medusa-onboard: configuration error: {cfg}: link_timeout: "
                                "Input should be a finite number")
    assert not (tmp_path / "logs").exists()  # before any log is opened


def test_medusa_onboard_refuses_an_inf_link_timeout() -> None:
    p = _run([str(BIN / "medusa-onboard"), "--config", str(VEHICLES / "follower.toml"),
              "--link-timeout", "inf", "--log-dir", "/tmp"])
    assert p.returncode == 2
    assert "--link-timeout" in p.stderr.splitlines()[-1]


# ------------------------------------------------------------------ a port in use
def test_medusa_sitl_run_names_a_port_in_use_and_its_holder_before_any_child(
        tmp_path: Path) -> None:
    base = free_port_base()
    port = sorted(run_ports(base, (1, 2, 3)))[3]
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", port))
    out = tmp_path / "out"
    try:
        p = _run([*medusa_sitl_argv(), "run", str(MISSIONS / "paper_lawnmower.toml"), "--out",
                  str(out), "--port-base", str(base), "--gcs-port", str(free_udp_port()),
                  "--vehicles", str(VEHICLES), "--quiet"])
    finally:
        busy.close()
    assert p.returncode == 2, p.stderr
    line = p.stderr.strip()
    assert f"UDP 127.0.0.1:{port} is in use by pid " in line and "\n" not in line
    assert not (out / "logs").exists()  # nothing started


def test_the_daemon_names_a_port_in_use_and_its_holder(tmp_path: Path) -> None:
    base = free_port_base()
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", base + 11))  # the follower's HIL port (B + 10 sysid + 1)
    try:
        p = _run([str(BIN / "medusa-onboard"), "--config", str(VEHICLES / "follower.toml"),
                  "--port-base", str(base), "--gcs-port", str(free_udp_port()), "--log-dir",
                  str(tmp_path)])
    finally:
        busy.close()
    assert p.returncode == 3, p.stderr
    assert (f"cannot bind 127.0.0.1:{base + 11}: [Errno 98] Address already in use (held by "
            f"pid {os.getpid()} (") in p.stderr


# ------------------------------------------------------------------ medusa-monitor flags
@pytest.mark.parametrize("argv", [
    ["udpin:127.0.0.1:70000"],
    ["udpin:nowhere"],
    ["/dev/no-such-tty,57600"],
    ["--keys", "/nonexistent"],
    ["--screenshot", "/nonexistent/dir/shot.svg"],
])
def test_medusa_monitor_flag_errors_exit_2_without_a_traceback(argv: list[str]) -> None:
    p = _run([str(BIN / "medusa-monitor"), *argv, "--no-tlog"], timeout=30)
    assert p.returncode == 2, p.stdout + p.stderr
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("medusa-monitor: error: argument"), lines
    assert "commands signed" not in p.stdout


# ------------------------------------------------------------------ medusa-onboard alone
def test_medusa_onboard_with_no_arguments_prints_its_usage_at_once() -> None:
    p = _run([str(BIN / "medusa-onboard")], timeout=20)
    assert p.returncode == 2
    assert p.stderr.startswith("usage: medusa-onboard")
    assert "give at least --config" in p.stderr


# ------------------------------------------------------------------ --parent-pid
def test_a_daemon_whose_parent_pid_is_gone_stops_by_itself(tmp_path: Path) -> None:
    """The fallback of PR_SET_PDEATHSIG: a shell starts the daemon with ``--parent-pid $$``
    and is SIGKILLed (no death signal is set up): the daemon stops, exit 0, within 5 s."""
    logs = tmp_path / "logs"
    daemon = (f"{BIN / 'medusa-onboard'} --config {VEHICLES / 'follower.toml'} --port-base "
              f"{free_port_base()} --gcs-port {free_udp_port()} --log-dir {logs} "
              "--parent-pid $$")
    sh = subprocess.Popen(["sh", "-c", f"{daemon} & echo $!; wait"], stdout=subprocess.PIPE,
                          stderr=subprocess.DEVNULL, text=True, cwd=ROOT)
    assert sh.stdout is not None
    pid = int(sh.stdout.readline())
    log = logs / "follower.log"
    deadline = time.monotonic() + 30
    while not (log.exists() and '"event": "start"' in log.read_text()):
        assert time.monotonic() < deadline, "the daemon did not start"
        time.sleep(0.1)
    sh.kill()
    sh.wait()
    t0 = time.monotonic()
    while Path(f"/proc/{pid}").exists() and time.monotonic() - t0 < 5.0:
        time.sleep(0.1)
    alive = Path(f"/proc/{pid}").exists()
    if alive:
        os.kill(pid, signal.SIGKILL)
    assert not alive, "the daemon outlived its parent by 5 s"
    stop = json.loads(log.read_text().splitlines()[-1])
    assert stop["event"] == "stop" and stop["exit_code"] == 0
    assert "--parent-pid" in stop["reason"]
