"""The orchestrator's child processes: each in its own session, its output in a log file.

A :class:`Child` is one process of a run (the world, or one vehicle's daemon) under a name
(``world``, ``follower``, ``leader2``, ``leader3``) and, for a daemon, a system id. Its
process group is its own (``start_new_session``), so a signal to it reaches everything it
started and nothing else, and a Ctrl-C in the orchestrator's terminal reaches only the
orchestrator, which stops the children itself. On Linux each child also gets SIGTERM
when the orchestrator dies, even by SIGKILL (``prctl(PR_SET_PDEATHSIG)``, set between fork
and exec: :func:`_die_with_parent`), so no world or daemon outlives it; the daemons also
get ``--parent-pid`` and check it themselves (the fallback where prctl is missing).
A daemon of a lockstep run that the world does not pace (``batch=True``) runs under
Linux's ``SCHED_BATCH`` policy (same priority, no wake-up preemption: :func:`_batch_policy`),
so the world's sensor frames to every vehicle go out before the first daemon woken by them
takes the world's core. Paced runs (``--realtime``, ``--speed``) keep the normal policy: there
a late wake-up is control-loop jitter.
:func:`stop_all` stops several at once within one grace period. :func:`process_state`
tells a stopped process from a running one (``/proc/PID/stat``) to name what became of a
silent process.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

GRACE = 3.0  # [s, wall] SIGTERM to SIGKILL: a daemon zeroes thrust and flushes in < 1 s
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _pdeathsig_setter() -> Callable[[], None] | None:
    """A function for ``preexec_fn`` that makes the child get SIGTERM when its parent
    dies (Linux), resolved here, before any fork; None elsewhere."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        prctl = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    term = int(signal.SIGTERM)

    def die_with_parent() -> None:
        prctl(PR_SET_PDEATHSIG, term, 0, 0, 0)

    return die_with_parent


_die_with_parent = _pdeathsig_setter()


def _batch_policy() -> None:
    """Put the calling process under ``SCHED_BATCH`` (Linux; nothing elsewhere or if the OS
    refuses). Why: the lockstep world sends each vehicle its sensor frame, one ``sendto``
    after the other, and waits for every answer. A daemon woken by its frame would
    otherwise preempt the world (the woken task has slept: the scheduler favours it) and
    run its whole frame before the world sends the next vehicle's (the world's time in
    ``sendto`` shows it: benchmarks/README.md), so the daemons can run one after the other
    even with a core free. ``SCHED_BATCH`` keeps its priority and its
    share of the CPU and only gives up preempting on wake-up (``sched(7)``); an
    unprivileged process may choose it. Nothing of the run's results depends on it: the
    lockstep orders every event."""
    policy = getattr(os, "SCHED_BATCH", None)
    if policy is None:
        return
    with contextlib.suppress(OSError):
        os.sched_setscheduler(0, policy, os.sched_param(0))


def _preexec(batch: bool) -> Callable[[], None] | None:
    """What runs in a child between fork and exec: the parent-death signal, and for a
    daemon the batch policy."""
    if not batch:
        return _die_with_parent
    die = _die_with_parent

    def setup() -> None:
        if die is not None:
            die()
        _batch_policy()

    return setup


class Child:
    """A subprocess in its own session; stdout to ``log`` too unless ``pipes`` (then the
    orchestrator reads its stdout and writes its stdin). ``log`` is appended to, so a
    restarted daemon keeps its earlier output. ``batch``: under ``SCHED_BATCH``
    (:func:`_batch_policy`; the daemons of an unpaced lockstep run)."""

    def __init__(self, name: str, argv: list[str], log: Path, sysid: int | None = None,
                 pipes: bool = False, batch: bool = False) -> None:
        self.name = name
        self.sysid = sysid
        self.argv = argv
        self.log_path = log
        self.log = log.open("ab")
        self.proc = subprocess.Popen(
            argv, stdin=subprocess.PIPE if pipes else subprocess.DEVNULL,
            stdout=subprocess.PIPE if pipes else self.log, stderr=self.log,
            start_new_session=True, preexec_fn=_preexec(batch),
        )
        self.started = time.monotonic()
        self.stopped = False  # SIGSTOPped by a stall fault (and not continued since)

    @property
    def pid(self) -> int:
        return self.proc.pid

    @property
    def label(self) -> str:
        """How messages name it: ``follower (sysid 1)``, ``world``."""
        return self.name if self.sysid is None else f"{self.name} (sysid {self.sysid})"

    def alive(self) -> bool:
        return self.proc.poll() is None

    def signal(self, sig: int) -> bool:
        """Send ``sig`` to the process group; False if it is gone."""
        try:
            os.killpg(self.proc.pid, sig)
        except ProcessLookupError:
            return False
        if sig == signal.SIGSTOP:
            self.stopped = True
        elif sig in (signal.SIGCONT, signal.SIGKILL):
            self.stopped = False
        return True

    def kill(self) -> int:
        """SIGKILL the group and reap the process; its exit code (-9)."""
        self.signal(signal.SIGKILL)
        code = self.proc.wait()
        self.log.close()
        return code

    def terminate(self) -> None:
        """SIGTERM the group, and SIGCONT it if stopped, so that the signal is handled."""
        if self.alive():
            self.signal(signal.SIGTERM)
            if self.stopped:
                self.signal(signal.SIGCONT)

    def state(self) -> str:
        """What became of it, for a message: ``exited with code N``, ``stopped by a
        signal`` or ``running but not answering``."""
        code = self.proc.poll()
        if code is not None:
            return f"exited with code {describe_exit(code)}"
        return {"T": "stopped by a signal", "t": "stopped by a debugger",
                "Z": "exited"}.get(process_state(self.proc.pid) or "", "not answering")

    def close(self) -> None:
        with contextlib.suppress(OSError):
            if self.proc.stdin is not None:
                self.proc.stdin.close()
        with contextlib.suppress(OSError):
            if self.proc.stdout is not None:
                self.proc.stdout.close()
        self.log.close()


def describe_exit(code: int) -> str:
    """``-9 (SIGKILL)`` for a signal, else the code."""
    if code < 0:
        try:
            return f"{code} ({signal.Signals(-code).name})"
        except ValueError:
            return str(code)
    return str(code)


def process_state(pid: int) -> str | None:
    """The state letter of ``/proc/PID/stat`` (``R`` running, ``S`` sleeping, ``T``
    stopped, ``Z`` zombie...), None when there is no such process."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text[text.rindex(")") + 2:].split(" ", 1)[0]  # the name may hold spaces


def stop_all(children: Sequence[Child], grace: float = GRACE) -> dict[str, int]:
    """SIGTERM every child at once, SIGKILL those still there after ``grace`` [s, wall];
    close their logs. Returns each child's exit code by name."""
    for c in children:
        c.terminate()
    deadline = time.monotonic() + grace
    for c in children:
        try:
            c.proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            c.signal(signal.SIGKILL)
            c.proc.wait()
    codes = {}
    for c in children:
        c.close()
        codes[c.name] = c.proc.returncode
    return codes
