"""Fixtures shared by the test files: free UDP ports found at run time.

No test uses a fixed port, so two copies of the suite (or a suite and a ``medusa-sitl run``)
on one machine never collide. A SITL run needs a block of consecutive ports
(``medusa_onboard.links.sim_ports``): :func:`free_port_base` picks a random block below the
kernel's ephemeral range (so no socket bound to port 0 can land in it) and checks that every
port of it is free on loopback, UDP and TCP, before handing it out.
"""

from __future__ import annotations

import os
import random
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

SIM_BLOCK = 40  # ports a SITL run uses: B .. B + 39 (medusa_onboard.links.sim_ports)
_rng = random.SystemRandom()  # never the seeded `random` of a test


def signing_now(ahead: float = 0.0) -> int:
    """A MAVLink 2 signing timestamp ``ahead`` [s] from now (10 us units since
    2015-01-01 00:00 UTC), for forged frames in the signing tests."""
    return int((time.time() + ahead - 1420070400.0) * 100_000)


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A port the kernel reports free for UDP on ``host`` (an ephemeral one)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _block_is_free(base: int, size: int) -> bool:
    socks = []
    try:
        for port in range(base, base + size):
            for kind in (socket.SOCK_DGRAM, socket.SOCK_STREAM):
                s = socket.socket(socket.AF_INET, kind)
                socks.append(s)
                s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        for s in socks:
            s.close()


def free_port_base(size: int = SIM_BLOCK, low: int = 10000, high: int = 32000) -> int:
    """Base of ``size`` consecutive free loopback ports in [low, high), chosen at random."""
    for _ in range(200):
        base = _rng.randrange(low, high - size, 100)  # 100-aligned: easy to read in logs
        if _block_is_free(base, size):
            return base
    raise RuntimeError(f"no {size} consecutive free ports in {low}..{high}")


@pytest.fixture
def port_base() -> int:
    """A free block of ports for one SITL run (world and three vehicles)."""
    return free_port_base()


@pytest.fixture
def udp_port() -> Callable[..., int]:
    """A function returning a fresh free UDP port on each call (``udp_port("::1")`` too)."""
    return free_udp_port


# ---------------------------------------------------------------- missions and the CLI
MISSIONS = Path(__file__).resolve().parents[1] / "configs" / "missions"
VEHICLES = MISSIONS.parent / "vehicles"


def short_mission(name: str) -> str:
    """A one-leg lawnmower mission (60 m, ends at about 121 s) for the multi-process SITL
    tests: its TOML text, named ``name``."""
    return f"""
name = "{name}"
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


@pytest.fixture(scope="session")
def mission_file(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Path]:
    """A function writing a small mission TOML and returning its path.

    ``mission_file(text, extends="paper_lawnmower_improved.toml", name="short.toml",
    folder=None)``: ``extends`` names a shipped mission (``configs/missions/``) the text is
    layered on (written as an absolute ``extends``); ``folder`` defaults to a fresh one.
    """

    def write(text: str, extends: str | None = None, name: str = "mission.toml",
              folder: Path | None = None) -> Path:
        head = f'extends = "{(MISSIONS / extends).as_posix()}"\n' if extends else ""
        path = (folder or tmp_path_factory.mktemp("mission")) / name
        path.write_text(head + text)
        return path

    return write


def medusa_sitl_argv() -> list[str]:
    """The installed ``medusa-sitl`` console script of this interpreter's environment."""
    exe = Path(sys.executable).parent / "medusa-sitl"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "sitl.cli"]


@pytest.fixture(scope="session")
def medusa_sitl() -> Callable[..., subprocess.CompletedProcess[str]]:
    """A function running ``medusa-sitl ARGS`` as a real process (``timeout`` [s], default
    600), returning it finished with its stdout and stderr as text."""

    def run(*args: str | Path, timeout: float = 600) -> subprocess.CompletedProcess[str]:
        return subprocess.run([*medusa_sitl_argv(), *map(str, args)], capture_output=True,
                              text=True, timeout=timeout)

    return run


def stop_process_group(proc: subprocess.Popen) -> None:
    """SIGINT to the process group of ``proc`` (started with ``start_new_session``; a
    ``medusa-sitl run`` stops its children on SIGINT), SIGKILL if it is not gone in 30 s."""
    if proc.poll() is not None:
        return
    os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
