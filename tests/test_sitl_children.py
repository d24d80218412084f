"""The orchestrator's children: a daemon of a lockstep run under SCHED_BATCH, the world not.

Real subprocesses: each child prints the scheduling policy and nice value it runs with.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from sitl.multiprocess.children import Child

pytestmark = pytest.mark.skipif(not hasattr(os, "SCHED_BATCH"), reason="Linux scheduling")

_REPORT = "import os; print(os.sched_getscheduler(0), os.nice(0), flush=True)"


def _policy_and_nice(tmp_path: Path, name: str, **kw: bool) -> tuple[int, int]:
    log = tmp_path / f"{name}.log"
    child = Child(name, [sys.executable, "-c", _REPORT], log, **kw)
    assert child.proc.wait(timeout=30) == 0
    child.log.close()
    policy, nice = log.read_text().split()
    return int(policy), int(nice)


def test_a_daemon_runs_under_sched_batch_at_the_orchestrators_nice(tmp_path):
    policy, nice = _policy_and_nice(tmp_path, "leader2", batch=True)
    assert policy == os.SCHED_BATCH
    assert nice == os.nice(0)  # the same priority: only the wake-up preemption goes


def test_the_world_keeps_the_normal_policy(tmp_path):
    policy, nice = _policy_and_nice(tmp_path, "world", pipes=False)
    assert policy == os.sched_getscheduler(0)
    assert nice == os.nice(0)


def test_the_supervisor_starts_every_daemon_with_batch(tmp_path, monkeypatch):
    """What ``medusa-sitl run`` starts for a vehicle: the supervisor's own spawn path."""
    from sitl.multiprocess import supervisor

    seen: list[dict] = []

    class Recording(Child):
        def __init__(self, *args, **kw) -> None:
            seen.append(kw)
            super().__init__(*args, **kw)

    monkeypatch.setattr(supervisor, "Child", Recording)
    sup = object.__new__(supervisor.Supervisor)
    spec = type("Spec", (), {"name": "leader3", "log": tmp_path / "leader3.log",
                             "argv": [sys.executable, "-c", _REPORT]})()
    sup.specs, sup.daemons, sup._event = {3: spec}, {}, lambda *a, **k: None
    child = sup._spawn(3)
    assert child.proc.wait(timeout=30) == 0
    child.log.close()
    assert seen[-1].get("batch") is True
    assert int((tmp_path / "leader3.log").read_text().split()[0]) == os.SCHED_BATCH
