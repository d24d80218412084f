"""The daemon's control loop: one control frame per sensor sample, lockstep or real time.

SITL (``sim`` profile, lockstep): every sample the world sends is a frame; no sample for
``link_timeout`` s of wall time (``start_timeout`` before the first one) means the world is
gone: exit 4. Hardware: at most ``control_rate`` frames per second of vehicle time (a sample
is taken when at least 0.9 / control_rate s have passed since the last frame; the others
are counted as ``skipped``). Until the first sample a line every :data:`WAIT_REPORT` s
says what the daemon waits for (also on stderr: a daemon started alone is not silent).
After each frame, ``after_frame(nav, out)`` writes the logs and the telemetry; a failure
there is logged (at most once per 10 s of wall time) and never touches control. An
exception inside a frame is logged and answered with zero thrust;
:data:`MAX_ERRORS_IN_ROW` in a row stop the daemon (exit 1).

:class:`StopRequest` is how SIGINT / SIGTERM reach the loop: it is set by the signal
handler and wakes the loop if it is waiting for a sample; the loop then returns 0.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
import math
import signal
import time
from collections.abc import AsyncIterator, Callable, Iterator

from medusa_onboard.daemon.exit_codes import EXIT_INTERNAL, EXIT_LINK_LOST, EXIT_OK
from medusa_onboard.daemon.frame import DaemonStats, FrameRunner
from medusa_onboard.daemon.logs import DAEMON_LOGGER
from medusa_onboard.roles.core_io import NavSample, TickOutput

log = logging.getLogger(DAEMON_LOGGER)

MAX_ERRORS_IN_ROW = 10
LOG_ERROR_PERIOD = 10.0  # s of wall time between two reports of failing logs / telemetry
WAIT_REPORT = 5.0  # [s, wall] between two "waiting for the first sensor frame" lines


class StopRequest:
    """Why the daemon stops: ``signal`` (name, once one arrived) and ``reason`` (text for
    the stop event, also set by the loop and the start-up)."""

    def __init__(self) -> None:
        self.signal: str | None = None
        self.reason = ""
        self._waiter: asyncio.Task | None = None

    def on_signal(self, sig: signal.Signals) -> None:
        """Signal handler: the first signal sets the reason; cancel a wait for a sample."""
        self.request(sig.name, f"{sig.name} received")

    def request(self, name: str, reason: str) -> None:
        """Stop as after a signal (``name`` in place of its name), e.g. when the process
        that started the daemon is gone. Only the first request counts: a repeated signal
        neither changes the reason nor cancels the task again."""
        if self.signal is not None:
            return
        self.signal = name
        self.reason = reason
        if self._waiter is not None:
            self._waiter.cancel()

    @contextlib.contextmanager
    def waiting(self) -> Iterator[None]:
        """While inside, a signal cancels the current task (it is waiting for a sample)."""
        self._waiter = asyncio.current_task()
        try:
            yield
        finally:
            self._waiter = None


class ControlLoop:
    """Takes samples from the vehicle link and runs a frame for each one it keeps."""

    def __init__(self, runner: FrameRunner, stop: StopRequest,
                 after_frame: Callable[[NavSample, TickOutput], None]) -> None:
        self.runner = runner
        self.links = runner.links
        self.s = runner.links.s
        self.stop = stop
        self._after_frame = after_frame
        rate = self.s.control_rate
        self._min_tick = 0.9 / rate if rate else 0.0  # s of vehicle time between frames
        self._t_tick: float | None = None
        self._errors_in_row = 0
        self._log_error_wall = -math.inf
        self.cpu0: float | None = None  # process CPU time at the first sample [s]

    @property
    def stats(self) -> DaemonStats:
        return self.runner.stats

    async def run(self) -> int:
        """The control loop; returns the exit code (reason in ``stop.reason``)."""
        # everything built so far lives for the whole run: keep it out of the garbage
        # collector's full passes, which otherwise stall a frame for tens of ms
        gc.collect()
        gc.freeze()
        it = self.links.vehicle.samples().__aiter__()
        first = True
        while self.stop.signal is None:
            nav = await self._next_sample(it, first)
            if not isinstance(nav, NavSample):
                return nav
            self.stats.samples += 1
            if first:
                first = False
                self.cpu0 = time.process_time()
                self.links.mark("vehicle", True)
            if self._min_tick and self._t_tick is not None and \
                    nav.t - self._t_tick < self._min_tick:
                self.stats.skipped += 1
                continue
            self._t_tick = nav.t
            out = await self._control(nav)
            if out is None:
                if self._errors_in_row >= MAX_ERRORS_IN_ROW:
                    self.stop.reason = f"{MAX_ERRORS_IN_ROW} control frames failed in a row"
                    return EXIT_INTERNAL
                continue
            self._record(nav, out)
            if not self.s.lockstep:
                # a backlog of samples never suspends anext(): let the flush and GCS tasks
                # run (in lockstep the world waits for us, so the queue is empty by now)
                await asyncio.sleep(0)
        return EXIT_OK

    async def _next_sample(self, it: AsyncIterator[NavSample], first: bool) -> NavSample | int:
        """The next sample, or the exit code: 0 after a signal, 4 when the link is lost."""
        s = self.s
        timeout = (s.start_timeout if first else s.link_timeout) if s.lockstep else None
        waiting = asyncio.create_task(self._say_waiting(timeout)) if first else None
        try:
            with self.stop.waiting():
                async with asyncio.timeout(timeout):
                    return await anext(it)
        except TimeoutError:
            what = "no first sensor frame" if first else "no sensor frame"
            self.stop.reason = f"world silent: {what} for {timeout:g} s"
            self.links.mark("vehicle", False)
            log.error("%s", self.stop.reason, extra={"event": "error", "what": "link lost"})
            return EXIT_LINK_LOST
        except StopAsyncIteration:
            self.stop.reason = "vehicle link closed"
            return EXIT_LINK_LOST
        except asyncio.CancelledError:
            if self.stop.signal is None:
                raise
            asyncio.current_task().uncancel()  # type: ignore[union-attr]
            return EXIT_OK
        finally:
            if waiting is not None:
                waiting.cancel()

    async def _say_waiting(self, timeout: float | None) -> None:
        """Every :data:`WAIT_REPORT` s of wall time until the first sensor frame: what the
        daemon waits for, so that a daemon started alone does not wait in silence."""
        t0 = time.monotonic()
        where = self.links.vehicle_where()
        while True:
            await asyncio.sleep(WAIT_REPORT)
            left = "" if timeout is None else f" (gives up after {timeout:g} s: exit 4)"
            log.info("waiting for the first sensor frame on %s: %.0f s so far%s", where,
                     time.monotonic() - t0, left, extra={"event": "waiting"})

    async def _control(self, nav: NavSample) -> TickOutput | None:
        """One frame; on an exception: log it, zero the thrust, return None."""
        try:
            out = await self.runner.frame(nav)
        except Exception as e:
            self.stats.frame_errors += 1
            self._errors_in_row += 1
            log.exception("control frame at t=%.3f failed: %s", nav.t, e,
                          extra={"event": "error", "t": nav.t})
            with contextlib.suppress(Exception):
                await self.links.vehicle.zero()
            self.runner.armed = False
            return None
        self._errors_in_row = 0
        return out

    def _record(self, nav: NavSample, out: TickOutput) -> None:
        try:
            self._after_frame(nav, out)
        except Exception as e:  # a full disk must not stop the vehicle
            self.stats.log_errors += 1
            now = time.monotonic()
            if now - self._log_error_wall > LOG_ERROR_PERIOD:
                self._log_error_wall = now
                log.exception("logs/telemetry at t=%.3f failed: %s", nav.t, e,
                              extra={"event": "error", "t": nav.t})
