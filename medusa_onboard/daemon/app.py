"""One daemon run, from the first log line to the last: :class:`Daemon` wires the pieces.

Given a :class:`~medusa_onboard.daemon.role_core.RunSetup` (settings, plan, role core) and
the open :class:`~medusa_onboard.daemon.logs.RunLogs`, :meth:`Daemon.main`:

1. installs the SIGINT / SIGTERM handlers and logs the ``start`` and ``config`` events;
2. opens the links (:mod:`~medusa_onboard.daemon.link_set`: vehicle interface, acoustic
   modem, surface radio for the leaders, GCS telemetry) and starts two tasks: the GCS
   heartbeat (:mod:`~medusa_onboard.daemon.gcs_feed`) and the monitor, which checks the
   links' states and flushes the logs every ``flush_period`` (<= 1 s of wall time) and,
   with ``--parent-pid``, stops the daemon (exit 0) once that process is gone;
3. runs the control loop (:mod:`~medusa_onboard.daemon.loop`, one frame of
   :mod:`~medusa_onboard.daemon.frame` per sensor sample), after each frame the follower's
   ``estimates.csv`` row, its new ``ranges.csv`` rows and the GCS telemetry;
4. shuts down, whatever happened: zero thrust, stop the tasks, last HEARTBEAT (POWEROFF),
   close the links, log the ``stop`` event (exit code, reason, every counter: the last
   line of ``NAME.log``), close the logs. A second SIGINT / SIGTERM changes nothing: the
   first one's reason is logged, and the exit code is the one the stop line names.

The clock is the world's (:class:`~medusa_onboard.common.clock.LockstepClock`, simulated
seconds) in the sim profile, the monotonic clock since start on hardware. The leaders'
coordination runs on their common clock instead: the world's time in SITL, GNSS time on
hardware, whose offset from this clock the vehicle link measures and hands to the core in
each sample (``NavSample.common_offset``, ``time_source`` of the hardware vehicle link).
Exit codes: :mod:`~medusa_onboard.daemon.exit_codes`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import signal
import sys
import time
from dataclasses import asdict
from typing import Any

from medusa_onboard.common.clock import Clock, LockstepClock, MonotonicClock
from medusa_onboard.daemon.exit_codes import EXIT_CONFIG, EXIT_INTERNAL, EXIT_LINK_START, EXIT_OK
from medusa_onboard.daemon.frame import FrameRunner
from medusa_onboard.daemon.gcs_control import GcsControl
from medusa_onboard.daemon.gcs_feed import GcsFeed
from medusa_onboard.daemon.link_set import LinkError, Links
from medusa_onboard.daemon.logs import DAEMON_LOGGER, RunLogs
from medusa_onboard.daemon.loop import ControlLoop, StopRequest
from medusa_onboard.daemon.role_core import RunSetup, plan_summary, role_report
from medusa_onboard.links.modem.evologics.settings import ModemSettingsError
from medusa_onboard.links.signing import FrameVerifier, rx_state_path, tx_state_path
from medusa_onboard.roles.core_io import NavSample, TickOutput
from medusa_onboard.roles.follower import Follower
from medusa_onboard.roles.leader_modes import mode_code, severity_of
from medusa_onboard.roles.modes import Transition

log = logging.getLogger(DAEMON_LOGGER)

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Daemon:
    """One vehicle's shell around its role core (see the module docstring)."""

    def __init__(self, run: RunSetup, logs: RunLogs, parent_pid: int | None = None) -> None:
        s = run.settings
        self.parent_pid = parent_pid  # --parent-pid: stop when this process is gone
        self.s = s
        self.run_setup = run
        self.core = run.core
        self.logs = logs
        self.clock: Clock = LockstepClock() if s.lockstep else MonotonicClock()
        self.links = Links(s, run.plan, self.clock, logs.tlog.write)
        self.runner = FrameRunner(run.core, self.links, logs.tlog.write)
        self.stop = StopRequest()
        self.loop = ControlLoop(self.runner, self.stop, self.after_frame)
        self.feed: GcsFeed | None = None
        gcs = self.links.gcs
        if gcs is not None and s.gcs is not None:
            self.feed = GcsFeed(gcs, self.runner, s.gcs.heartbeat_period, gcs.mission)
            gcs.handler = GcsControl(run.core, self.clock, run.plan.formation.speed,
                                     on_change=self._drain_modes,
                                     centre=run.plan.centre_path())
        self._tasks: list[asyncio.Task] = []

    def _open_verifier(self) -> None:
        """The command key's signature check, with its replay state in ``signing_state``
        (default: the log folder), ``NAME.gcs.rx-signing.json``, and the signing of the
        telemetry with it (``NAME.gcs.tx-signing.json``); none without a key (every command
        and parameter set is then refused, and a warning logged)."""
        s, gcs = self.s, self.links.gcs
        if s.signing_state_in_cwd:
            log.warning("replay-protection state in %s, the default logs/ of the current "
                        "folder: a daemon started elsewhere forgets what it accepted (set "
                        "[security] state_dir)", s.signing_state,
                        extra={"event": "security", "state_dir": str(s.signing_state)})
        if gcs is None:
            return
        if s.command_key is None:
            log.warning("no [security] command_key: every command and parameter set will be "
                        "refused", extra={"event": "security", "command_key": None})
            return
        folder = s.signing_state if s.signing_state is not None else self.logs.dir
        gcs.verifier = FrameVerifier(s.command_key, rx_state_path(folder, f"{s.name}.gcs"))
        gcs.sign(s.command_key, tx_state_path(folder, f"{s.name}.gcs"))

    async def main(self) -> int:
        """Open, run, shut down; returns the exit code."""
        loop = asyncio.get_running_loop()
        for sig in _SIGNALS:
            loop.add_signal_handler(sig, self.stop.on_signal, sig)
        self._log_start()
        code = EXIT_OK
        try:
            self._open_verifier()
        except (OSError, ValueError) as e:
            log.error("%s", e, extra={"event": "error", "what": "command key"})
            self.stop.reason = str(e)
            await self.shutdown(EXIT_CONFIG)
            return EXIT_CONFIG
        try:
            await self.links.open(lambda: self.stop.signal is not None)
            if self.feed is not None:
                self._tasks.append(asyncio.create_task(self.feed.heartbeat_loop(),
                                                       name="gcs-heartbeat"))
            self._tasks.append(asyncio.create_task(self._monitor_loop(), name="flush-monitor"))
            code = await self.loop.run()
        except LinkError as e:
            log.error("%s", e, extra={"event": "error", "what": "link failure at start"})
            self.stop.reason = str(e)
            code = EXIT_LINK_START
        except ModemSettingsError as e:  # the modem read back other settings than asked
            log.error("%s", e, extra={"event": "error", "what": "modem settings"})
            self.stop.reason = str(e)
            code = EXIT_CONFIG
        except Exception as e:
            log.exception("internal error: %s", e, extra={"event": "error"})
            self.stop.reason = f"internal error: {type(e).__name__}: {e}"
            code = EXIT_INTERNAL
        await self.shutdown(code)
        return code

    def _log_start(self) -> None:
        s = self.s
        log.info("start: %s, sysid %d (%s), profile %s, mission %s", s.name, s.sysid, s.role,
                 s.profile, s.mission,
                 extra={"event": "start", "vehicle": s.name, "sysid": s.sysid, "role": s.role,
                        "profile": s.profile, "pid": os.getpid(), "argv": sys.argv})
        log.info("config", extra={"event": "config", "settings": s.summary(),
                                  "plan": plan_summary(self.run_setup.plan)})

    def _drain_modes(self) -> None:
        self._log_modes(self.core.drain_transitions())

    def after_frame(self, nav: NavSample, out: TickOutput) -> None:
        """Logs and telemetry of the frame just run at ``nav.t`` (never affects control)."""
        t = nav.t
        core = self.core
        self._drain_modes()
        est: dict[str, float] | None = None
        if isinstance(core, Follower):
            est = core.estimates(t)
            logs = self.logs
            if logs.estimates is not None:
                logs.estimates.write([t, *(est[c] for c in logs.estimates.columns[1:])])
            for ev in core.drain_events():
                mm = ev.measurement
                if logs.ranges is not None:
                    logs.ranges.write([ev.t, mm.t_mid, mm.leader, mm.range, ev.accepted,
                                       mm.heading])
        if self.feed is not None:
            self.feed.publish(nav, out, est)

    def _log_modes(self, transitions: list[Transition]) -> None:
        """Each mode change: a row of ``NAME.modes.csv``, a ``mode`` event, a STATUSTEXT
        and the HEARTBEAT's custom_mode."""
        for tr in transitions:
            sysid = self.s.sysid
            self.logs.modes.write([tr.t, sysid, tr.new.value, tr.reason])
            self.logs.modes.flush()  # a few rows a run: a killed daemon keeps its last mode
            log.info("mode %s: %s", tr.new.value, tr.reason,
                     extra={"event": "mode", "t": tr.t, "mode": tr.new.value,
                            "old": None if tr.old is None else tr.old.value,
                            "reason": tr.reason})
            if self.links.gcs is not None:
                self.links.gcs.custom_mode = mode_code(tr.new)
                self.links.gcs.statustext(f"{tr.new.value}: {tr.reason}",
                                          severity_of(tr.new))

    async def _monitor_loop(self) -> None:
        while True:
            await asyncio.sleep(self.s.flush_period)
            if self.parent_pid is not None and os.getppid() != self.parent_pid:
                self.stop.request("PARENT", f"the process that started it (pid "
                                  f"{self.parent_pid}, --parent-pid) is gone")
            try:
                self.links.check()
                self.logs.flush()
            except Exception:
                log.exception("flush / link monitor failed", extra={"event": "error"})

    def reports(self) -> dict[str, Any]:
        """Counters of the daemon, its links and its core (for the stop event)."""
        cpu0 = self.loop.cpu0
        links = self.links.reports()
        return {
            "daemon": {**asdict(self.runner.stats), "cpu_seconds": time.process_time(),
                       "loop_cpu_seconds": (time.process_time() - cpu0
                                            if cpu0 is not None else 0.0)},
            "vehicle": links.pop("vehicle"),
            "modem": links.pop("modem"),
            "codec": self.core.codec.stats.as_dict(),
            **links,
            **role_report(self.core),
        }

    async def shutdown(self, code: int) -> None:
        """Zero thrust, close the links, write the stop event, flush the logs."""
        with contextlib.suppress(Exception):
            await self.links.vehicle.zero()
        self.runner.armed = False
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(BaseException):
                await task
        self._tasks = []
        reports: dict[str, Any] = {}
        try:
            reports = self.reports()
        except Exception:
            log.exception("collecting the reports failed", extra={"event": "error"})
        if self.feed is not None:
            self.feed.power_off()
        await self.links.close()
        reason = self.stop.reason
        log.info("stop: exit %d (%s)", code, reason or "done",
                 extra={"event": "stop", "exit_code": code, "reason": reason,
                        "t": self.clock.now(), "reports": reports})
        self.logs.close()  # "stop" is the last line of the JSON log, whatever logs later
        _ignore_signals(asyncio.get_running_loop())


def _ignore_signals(loop: asyncio.AbstractEventLoop) -> None:
    """From the stop line on, SIGINT / SIGTERM are ignored, so that the exit code is the
    one it names. Until then the handlers of :meth:`Daemon.main` stay installed, where a
    repeated signal changes nothing: a SIGKILLed orchestrator's daemons get its death signal
    (``PR_SET_PDEATHSIG``) once per thread of the orchestrator that dies after another
    (the kernel hands the child to the next live thread, and signals it each time), and
    SIGTERM's default action would kill the daemon before its stop line."""
    # remove_signal_handler puts SIG_DFL back: blocked meanwhile, a signal cannot find the
    # default action between the two calls (it stays pending, and SIG_IGN discards it)
    signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    try:
        for sig in _SIGNALS:
            loop.remove_signal_handler(sig)
            signal.signal(sig, signal.SIG_IGN)
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)
