"""The orchestrator's watch over a run's processes: faults, deaths, the watchdog, signals.

:class:`Supervisor` starts the world (and waits for its ``ready``), then the daemons,
and reads the world's lines (:mod:`sitl.multiprocess.protocol`) until the world's stdout
ends. It acts on what the world asks for at the fault's simulated time: ``kill`` (SIGKILL
of the daemon's process group, reaped), ``restart`` (the same daemon command again, its
logs appended), ``stall`` (SIGSTOP now, SIGCONT after the stall's wall seconds) and answers
``ok``. Between lines it checks, every 0.1 s of wall time:

- a daemon that died unplanned: with ``[sitl] restart_on_death`` the world is told
  (``died I CODE``) and restarts it ``restart_delay`` later (at most :data:`MAX_RESTARTS`
  times per vehicle); otherwise the run ends, naming it and its exit code;
- the watchdog: no line from the world for ``watchdog_timeout`` s of wall time (the world
  prints at least every 0.25 s, also while it waits): the run ends, naming the world;
- SIGINT / SIGTERM to the orchestrator: the run ends;
- every :data:`TICK` s, ``tick()`` (the run's ``modes.csv``, merged as it goes).

With emulated modems (``[sitl] modem = "evologics"``, :mod:`sitl.emulator.lockstep`) one
emulator per vehicle is started after the world's ``ready``, and the daemons once every
emulator said ``ready`` (its AT port listens: their drivers connect at once); an emulator
that dies ends the run, naming it.

However the run ends, the daemons are stopped first (SIGTERM, and SIGCONT to a stopped
one, so that each zeroes its thrust and flushes its logs; SIGKILL after a grace of
:data:`~sitl.multiprocess.children.GRACE` s), then the emulated modems, then the world
(which writes ``world.json`` on SIGTERM). Every failure message names the process by its
vehicle name and system id;
:attr:`Outcome.events` records what was injected and what happened, with the simulated
time last heard from the world and the wall time since the start [s].
"""

from __future__ import annotations

import contextlib
import math
import queue
import select
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from sitl.mission import SitlSection
from sitl.multiprocess import protocol
from sitl.multiprocess.children import Child, describe_exit, stop_all
from sitl.multiprocess.protocol import Line
from sitl.results.outputs import EXIT_OUTPUT  # also medusa-onboard's code for its logs

MAX_RESTARTS = 5  # restart_on_death: per vehicle, then a death ends the run
POLL = 0.1  # [s, wall] the longest the orchestrator sleeps between checks
WORLD_ERROR = "error "  # the world's line before it exits 5: what it could not write
TICK = 1.0  # [s, wall] between two calls of the run's tick (modes.csv merged so far)
WORLD_EXIT_WAIT = 3.0  # [s, wall] for the world to exit by itself once it said why
_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@dataclass
class DaemonSpec:
    """How to start one vehicle's daemon (again): its name, system id, command, log."""

    name: str
    sysid: int
    argv: list[str]
    log: Path


@dataclass
class Outcome:
    """How a run ended: ``failure`` (None: the world finished the mission) names the
    process; ``signal`` the SIGINT/SIGTERM that stopped it; ``t`` the simulated time last
    heard from the world [s]; every child's last exit code by name; the events."""

    failure: str | None = None
    signal: int | None = None
    t: float = 0.0
    exit_codes: dict[str, int] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)
    stop_wall: float = math.nan  # [s, wall] from the decision to stop to every child gone
    disk: bool = False  # the failure: a process could not write its files (exit 5)

    def as_dict(self) -> dict[str, Any]:
        return {"failure": self.failure,
                "signal": None if self.signal is None else signal.Signals(self.signal).name,
                "t": self.t, "stop_seconds": self.stop_wall, "exit_codes": self.exit_codes,
                "events": self.events}


def last_line(log: Path) -> str:
    """The last line of a child's log (its one-line reason), or the log's name."""
    try:
        lines = log.read_text(errors="replace").strip().splitlines()
    except OSError:
        lines = []
    return lines[-1] if lines else f"see {log}"


def _reader(stream: IO[bytes], into: queue.Queue) -> None:
    for raw in stream:
        into.put(raw.decode(errors="replace"))
    into.put(None)  # the end of the world's stdout


class Supervisor:
    """One run's processes, watched (see the module docstring)."""

    def __init__(self, world_argv: list[str], world_log: Path, daemons: list[DaemonSpec],
                 cfg: SitlSection, progress: Callable[[float], None] | None = None,
                 tick: Callable[[], None] | None = None,
                 modems: list[DaemonSpec] | None = None, batch: bool = False) -> None:
        self.world_argv = world_argv
        # the daemons under SCHED_BATCH (sitl.multiprocess.children): only in a run the
        # world does not pace, where no one waits on a daemon's wake-up but the world
        self.batch = batch
        self.modem_specs = modems or []
        self.modems: list[Child] = []
        self.world_log = world_log
        self.specs = {d.sysid: d for d in daemons}
        self.cfg = cfg
        self.progress = progress
        self.tick = tick
        self.out = Outcome()
        self.world: Child | None = None
        self.daemons: dict[int, Child] = {}
        self.planned_down: set[int] = set()  # killed by a fault, or reported dead to the world
        self.restarts = dict.fromkeys(self.specs, 0)
        self._lines: queue.Queue[str | None] = queue.Queue()
        self._timers: list[tuple[float, Child]] = []  # (wall deadline, child to SIGCONT)
        self._signal: int | None = None
        self._said_why = False  # the world named the culprit and is exiting by itself
        self._world_error = ""  # what the world could not write (its ``error`` line)
        self._wall0 = time.monotonic()

    # ------------------------------------------------------------------ the run
    def run(self) -> Outcome:
        """Start, watch, stop; never leaves a child behind."""
        previous = self._install_signals()
        try:
            if self._start():
                self._watch()
        finally:
            t_stop = time.monotonic()
            self._stop()
            self.out.stop_wall = time.monotonic() - t_stop
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        if self._signal is not None and self.out.signal is None:
            self.out.signal = self._signal
        return self.out

    def _install_signals(self) -> dict[int, Any]:
        previous: dict[int, Any] = {}
        if threading.current_thread() is not threading.main_thread():
            return previous  # only the main thread gets signals (and may set handlers)
        for sig in _SIGNALS:
            previous[sig] = signal.signal(sig, self._on_signal)
        return previous

    def _on_signal(self, signum: int, frame: object) -> None:
        if self._signal is None:
            self._signal = signum

    def _start(self) -> bool:
        """The world, its ``ready``, then the daemons; False (failure set) if it failed."""
        self.world = Child("world", self.world_argv, self.world_log, pipes=True)
        self._event("start", None, process="world", pid=self.world.pid)
        threading.Thread(target=_reader, args=(self.world.proc.stdout, self._lines),
                         daemon=True).start()
        deadline = time.monotonic() + self.cfg.startup_timeout
        while True:
            if self._interrupted():
                return False
            try:
                line = self._lines.get(timeout=POLL)
            except queue.Empty:
                if time.monotonic() > deadline:
                    self._fail(f"world did not start within {self.cfg.startup_timeout:g} s "
                               f"(see {self.world_log})")
                    return False
                continue
            if line is None:
                code = self.world.proc.wait()
                self._fail(f"world exited with code {describe_exit(code)} before it was "
                           f"ready (see {self.world_log})")
                return False
            if line.strip() == "ready":
                break
        for spec in self.modem_specs:
            child = Child(spec.name, spec.argv, spec.log, sysid=spec.sysid, pipes=True)
            self.modems.append(child)
            self._event("start", None, process=child.label, pid=child.pid)
        if not all(self._listening(m, deadline) for m in self.modems):
            return False
        for sysid in sorted(self.specs):
            self._spawn(sysid)
        return True

    def _listening(self, m: Child, deadline: float) -> bool:
        """Wait for an emulated modem's ``ready`` (its AT port listens: the daemon's driver
        connects at once); False (failure set) if it exits or the startup time runs out."""
        assert m.proc.stdout is not None
        while True:
            if self._interrupted():
                return False
            ready, _, _ = select.select([m.proc.stdout], [], [], POLL)
            if ready:
                line = m.proc.stdout.readline().decode(errors="replace")
                if line.startswith("ready"):
                    return True
                if not line:
                    self._fail(f"{m.label} exited with code {describe_exit(m.proc.wait())} "
                               f"before it listened (see {m.log_path})", process=m.label)
                    return False
            elif time.monotonic() > deadline:
                self._fail(f"{m.label} did not listen within {self.cfg.startup_timeout:g} s "
                           f"(see {m.log_path})", process=m.label)
                return False

    def _spawn(self, sysid: int) -> Child:
        s = self.specs[sysid]
        child = Child(s.name, s.argv, s.log, sysid=sysid, batch=self.batch)
        self.daemons[sysid] = child
        self._event("start", sysid, pid=child.pid)
        return child

    def _watch(self) -> None:
        last = next_tick = time.monotonic()
        while True:
            try:
                line = self._lines.get(timeout=POLL)
            except queue.Empty:
                line = ""
            now = time.monotonic()
            if line is None:
                self._world_ended()
                return
            if line.startswith(WORLD_ERROR):  # the world's last word before its exit 5
                self._world_error = line[len(WORLD_ERROR):].strip()
            if line:
                last = now
                msg = protocol.parse(line)
                if msg is not None:
                    self._on_line(msg)
            if self.out.failure is not None or self._interrupted():
                return
            self._continue_stalled(now)
            if self.tick is not None and now >= next_tick:
                next_tick = now + TICK
                self.tick()
            self._check_daemons()
            if self.out.failure is not None:
                return
            if now - last > self.cfg.watchdog_timeout:
                self._fail(f"world frozen at t = {self.out.t:.1f} s: no progress for "
                           f"{now - last:.1f} s (watchdog_timeout {self.cfg.watchdog_timeout:g} s)",
                           process="world")
                return

    def _interrupted(self) -> bool:
        if self._signal is None:
            return False
        name = signal.Signals(self._signal).name
        self.out.signal = self._signal
        self._fail(f"interrupted by {name}")
        return True

    # ------------------------------------------------------------------ the world's lines
    def _on_line(self, m: Line) -> None:
        if m.word in ("t", "alive", "done"):
            self.out.t = m.t
            if m.word != "alive" and self.progress is not None:
                self.progress(m.t)
        elif m.word == "fault":
            self.out.t = m.t
            self._fault(m)
        elif m.word == "up":
            self.out.t = m.t
            self._event("answered after restart", m.sysid, wall_after_restart=m.wall)
        elif m.word in ("stalled", "nostart"):
            self.out.t = m.t
            self._said_why = True
            child = self.daemons[m.sysid]
            if m.word == "stalled":
                why = (f"{child.label} stalled: {child.state()}, no answer for {m.wall:.1f} s "
                       f"at t = {m.t:.1f} s")
            else:
                why = (f"{child.label} did not answer within {m.wall:.1f} s of its restart at "
                       f"t = {m.t:.1f} s: {child.state()}")
            self._fail(f"{why} (see {child.log_path})", process=child.label)

    def _fault(self, m: Line) -> None:
        if m.kind == "world_freeze":
            self._event("world_freeze", None, wall_seconds=m.wall)
            return
        i = m.sysid
        child = self.daemons.get(i)
        if m.kind == "kill" and child is not None:
            pid = child.pid
            code = child.kill()
            self.out.exit_codes[child.name] = code  # until a restarted one exits
            self.planned_down.add(i)
            self._event("kill", i, pid=pid, exit_code=code)
        elif m.kind == "restart":
            self._event("restart", i)
            self._spawn(i)
            self.planned_down.discard(i)
        elif m.kind == "stall" and child is not None:
            child.signal(signal.SIGSTOP)
            self._timers.append((time.monotonic() + m.wall, child))
            self._event("stall", i, pid=child.pid, wall_seconds=m.wall)
        self._tell_world(protocol.OK)

    def _continue_stalled(self, now: float) -> None:
        due = [c for deadline, c in self._timers if deadline <= now]
        self._timers = [(d, c) for d, c in self._timers if d > now]
        for c in due:
            if c.alive() and c.signal(signal.SIGCONT):
                self._event("continue", c.sysid, pid=c.pid)

    def _check_daemons(self) -> None:
        for m in self.modems:
            if not m.alive():
                self._fail(f"{m.label} died: exit code {describe_exit(m.proc.returncode)} at "
                           f"t = {self.out.t:.1f} s (see {m.log_path})", process=m.label)
                return
        for i, child in self.daemons.items():
            if i in self.planned_down or child.alive():
                continue
            code = child.proc.returncode
            self._event("died", i, pid=child.pid, exit_code=code)
            if self.cfg.restart_on_death and self.restarts[i] < MAX_RESTARTS:
                self.restarts[i] += 1
                self.planned_down.add(i)
                child.close()
                self._tell_world(protocol.died(i, code))
                continue
            if code == EXIT_OUTPUT:  # the daemon's own code for a log it cannot write
                self.out.disk = True
                self._fail(f"{child.label}: {last_line(child.log_path)} (at t = "
                           f"{self.out.t:.1f} s)", process=child.label)
                return
            self._fail(f"{child.label} died: exit code {describe_exit(code)} at t = "
                       f"{self.out.t:.1f} s (see {child.log_path})", process=child.label)
            return

    def _world_ended(self) -> None:
        assert self.world is not None
        code = self.world.proc.wait()
        self.out.exit_codes["world"] = code
        if self.out.failure is None and code == EXIT_OUTPUT:
            self.out.disk = True
            why = self._world_error or last_line(self.world_log)
            self._fail(f"world: {why} (at t = {self.out.t:.1f} s)", process="world")
        elif self.out.failure is None and code != 0:
            self._fail(f"world exited with code {describe_exit(code)} at t = {self.out.t:.1f} s "
                       f"(see {self.world_log})", process="world")

    def _tell_world(self, text: str) -> None:
        stdin = self.world.proc.stdin if self.world is not None else None
        if stdin is None:
            return
        with contextlib.suppress(OSError, ValueError):
            stdin.write((text + "\n").encode())
            stdin.flush()

    # ------------------------------------------------------------------ records
    def _fail(self, why: str, process: str | None = None) -> None:
        if self.out.failure is None:
            self.out.failure = why
            self._event("failure", None, process=process, why=why)

    def _event(self, what: str, sysid: int | None, **extra: Any) -> None:
        ev: dict[str, Any] = {"what": what}
        if sysid is not None:
            spec = self.specs.get(sysid)
            ev["process"] = f"{spec.name} (sysid {sysid})" if spec else f"sysid {sysid}"
            ev["sysid"] = sysid
        ev.update(t=round(self.out.t, 3), wall=round(time.monotonic() - self._wall0, 3))
        ev.update({k: v for k, v in extra.items() if v is not None})
        self.out.events.append(ev)

    # ------------------------------------------------------------------ the end
    def _stop(self) -> None:
        """Daemons first (they zero thrust and flush), then the world."""
        daemons = [c for c in self.daemons.values() if c.alive() or not c.log.closed]
        codes = stop_all(daemons)
        codes.update(stop_all([m for m in self.modems if m.alive() or not m.log.closed]))
        if self.world is not None:
            if self._said_why or self.out.failure is None:  # it is on its way out
                with contextlib.suppress(Exception):
                    self.world.proc.wait(WORLD_EXIT_WAIT)
            codes.update(stop_all([self.world]))
        self.out.exit_codes.update(codes)
        self._event("stopped", None, exit_codes=dict(self.out.exit_codes))
