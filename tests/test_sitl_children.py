"""The orchestrator's children: a daemon of an unpaced lockstep run under SCHED_BATCH, the
world (and a paced run's daemons) not.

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


@pytest.mark.parametrize("batch", [True, False])
def test_the_supervisor_starts_its_daemons_batch_only_when_asked(batch, tmp_path):
    """What ``medusa-sitl run`` starts for a vehicle (the supervisor's own spawn path):
    SCHED_BATCH in an unpaced lockstep run (``run_mission`` asks for it at speed 0), the
    normal policy in a paced one."""
    from sitl.mission import SitlSection
    from sitl.multiprocess.supervisor import DaemonSpec, Supervisor

    spec = DaemonSpec("leader3", 3, [sys.executable, "-c", _REPORT], tmp_path / "leader3.log")
    sup = Supervisor([], tmp_path / "world.log", [spec], SitlSection(), batch=batch)
    child = sup._spawn(3)
    assert child.proc.wait(timeout=30) == 0
    child.log.close()
    policy = int(spec.log.read_text().split()[0])
    assert policy == (os.SCHED_BATCH if batch else os.sched_getscheduler(0))
