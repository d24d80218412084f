"""Helpers for the modem driver tests: an out-of-process pty modem and an event-loop lag meter.

Timing in these tests is asserted as orderings and as bounds derived from what the driver
must do, in one clock: CLOCK_MONOTONIC, which ``time.monotonic()`` reads in every process
and which :class:`~medusa_onboard.common.clock.MonotonicClock` is built on. The only slack
that is not physical is the test process's own scheduling delay, and that is measured
(:class:`LoopLag`) rather than guessed: this VM's host stalls a process for ~100 ms at times,
and a fixed window either hides bugs or fails under load.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any

from medusa_onboard.common.clock import MonotonicClock

PEER_SCRIPT = Path(__file__).with_name("_peer_pty_modem.py")
EPS = 1e-3
"""Resolution of a cross-process ordering [s]: far above the microsecond between reading
time.monotonic() and clock.now() when mapping one onto the other, far below anything the
tests measure."""


async def wait_until(cond: Callable[[], Any], timeout: float = 5.0, what: str = "") -> None:
    """Poll ``cond`` every 5 ms; AssertionError after ``timeout`` seconds."""
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while not cond():
        if loop.time() > end:
            raise AssertionError(f"not within {timeout} s: {what or cond}")
        await asyncio.sleep(0.005)


class LoopLag:
    """Measures how late the running event loop gets round to things.

    A heartbeat sleeps ``TICK`` and records how much later than due it woke. Whatever holds
    the loop back (the host descheduling the process, CPU contention, the GIL, a long
    callback) holds the heartbeat back too: a stall of d seconds makes a heartbeat at least
    d - TICK late. So a timer due at D (or a callback made ready at D) has run, and read the
    clock, by D + :attr:`late`, which allows for two stalls landing in that one delay.

    Use as ``async with LoopLag() as lag:`` around the events measured; read ``lag.late``
    after the block (leaving it waits two ticks, so a stall right at the end is counted).
    """

    TICK = 0.002

    def __init__(self) -> None:
        self.max = 0.0
        self._task: asyncio.Task[None] | None = None

    @property
    def late(self) -> float:
        """Upper bound on one scheduling delay of this loop during the block [s]."""
        return 2.0 * (self.max + self.TICK)

    async def _beat(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            due = loop.time() + self.TICK
            await asyncio.sleep(self.TICK)
            self.max = max(self.max, loop.time() - due)

    async def __aenter__(self) -> LoopLag:
        self._task = asyncio.get_running_loop().create_task(self._beat())
        await asyncio.sleep(0)
        return self

    async def __aexit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        assert self._task is not None
        if et is None:
            await asyncio.sleep(2 * self.TICK)
        self._task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await self._task


class PtyPeer:
    """Client of ``_peer_pty_modem.py``: a pty whose master end is held by another process.

    Times are on the test's vehicle clock (``clock.now()``). ``rx`` lists what the driver
    wrote, as (time the peer's read returned, bytes): a byte's time is never before the
    driver wrote it, and an event-loop stall of the test process cannot move it.
    """

    def __init__(self, proc: asyncio.subprocess.Process, clock: MonotonicClock, slave: str):
        self._proc = proc
        self.slave = slave
        # vehicle time = monotonic time - offset (MonotonicClock counts from its start)
        self._offset = time.monotonic() - clock.now()
        self.rx: list[tuple[float, bytes]] = []
        self._ids = itertools.count()
        self._acks: dict[int, asyncio.Future[float]] = {}
        self._unplugged = asyncio.get_running_loop().create_future()
        self._reader = asyncio.get_running_loop().create_task(self._read_events())

    @classmethod
    async def start(cls, clock: MonotonicClock, timeout: float = 30.0) -> PtyPeer:
        proc = await asyncio.create_subprocess_exec(
            sys.executable, "-I", "-S", str(PEER_SCRIPT),
            stdin=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE,
        )
        assert proc.stdout is not None
        try:
            line = await asyncio.wait_for(proc.stdout.readline(), timeout)
            ready = json.loads(line)
            assert ready["ev"] == "ready", ready
        except BaseException:
            proc.kill()
            await asyncio.wait_for(proc.wait(), 10.0)
            raise
        return cls(proc, clock, ready["slave"])

    async def _read_events(self) -> None:
        """Ends when the peer exits (end of its stdout) or on close()."""
        assert self._proc.stdout is not None
        while line := await self._proc.stdout.readline():
            ev = json.loads(line)
            kind = ev["ev"]
            if kind == "rx":
                self.rx.append((ev["t"] - self._offset, bytes.fromhex(ev["hex"])))
            elif kind == "wrote":
                fut = self._acks.pop(ev["id"])
                if not fut.done():
                    fut.set_result(ev["t"] - self._offset)
            elif kind == "unplugged" and not self._unplugged.done():
                self._unplugged.set_result(None)

    def _send(self, cmd: dict[str, Any]) -> None:
        assert self._proc.stdin is not None
        self._proc.stdin.write(json.dumps(cmd).encode() + b"\n")

    async def write(self, data: bytes, timeout: float = 5.0) -> float:
        """Make the 'modem' put ``data`` on the line; returns the vehicle time just before
        the peer's write (no byte of it can reach the driver earlier)."""
        i = next(self._ids)
        fut: asyncio.Future[float] = asyncio.get_running_loop().create_future()
        self._acks[i] = fut
        self._send({"op": "write", "id": i, "hex": data.hex()})
        return await asyncio.wait_for(fut, timeout)

    def received(self) -> bytes:
        return b"".join(d for _, d in self.rx)

    def byte_times(self) -> list[float]:
        """The time of every received byte (the time of the read that brought it)."""
        return [t for t, chunk in self.rx for _ in chunk]

    async def wait_received(self, n: int, timeout: float = 5.0) -> None:
        await wait_until(lambda: len(self.received()) >= n, timeout, f"{n} bytes at the peer")

    async def unplug(self, timeout: float = 5.0) -> None:
        """Close the pty (master and the peer's slave fd): the device is gone."""
        self._send({"op": "unplug"})
        await asyncio.wait_for(asyncio.shield(self._unplugged), timeout)
        await self.close()

    async def close(self, timeout: float = 5.0) -> None:
        """End the peer (end of its stdin), killing it if it does not exit in time."""
        proc = self._proc
        if proc.returncode is None:
            assert proc.stdin is not None
            with contextlib.suppress(OSError):
                proc.stdin.close()
            try:
                await asyncio.wait_for(proc.wait(), timeout)
            except TimeoutError:
                proc.kill()
                await asyncio.wait_for(proc.wait(), timeout)
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._reader, timeout)
        self._reader.cancel()
