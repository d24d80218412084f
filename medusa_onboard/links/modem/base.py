"""The acoustic modem driver abstraction (small, like Goby3's ``ModemDriverBase``).

A driver moves opaque *packets* (bytes: one or more MAVLink 2 frames) over an acoustic
modem. The ranging protocol on top needs two things from it, both on the vehicle's clock
(:class:`~medusa_onboard.common.clock.Clock`, seconds):

* for every received packet the time its acoustic reception STARTED (``t_rx_start``), and
  the time the driver had it (``t_available``): :class:`ReceivedPacket`;
* transmissions that start at a requested time: :meth:`ModemDriver.send` takes the start
  time and a ``build(t_tx)`` callback that is called at the moment of transmission with the
  actual start time, so the payload is fresh (Goby3 pulls data the same way).

Errors inside a driver never propagate to the daemon: they are logged (stdlib
``logging``), counted in the :class:`LinkReport` and the driver keeps going.

Modems with a clock of their own (EvoLogics S2C: microsecond stamps of every send and
receive) do better than the host's clock, and say so with :attr:`ModemDriver.modem_clock`:

* a received packet also carries its reception start in the modem's clock
  (``ReceivedPacket.t_rx_modem``, seconds);
* :meth:`ModemDriver.send` takes ``t_send_modem``: the transmission starts at exactly that
  modem time (a synchronous instant message), and the driver calls
  ``build(t_tx, t_tx_modem)`` with both instants;

so a two-way range can be measured on one modem's clock, with no host latency in it.
Drivers without a clock call ``build(t_tx)`` and leave ``t_rx_modem`` None.

Configuration lives in :mod:`medusa_onboard.links.modem.configs` and the name -> driver
table in :mod:`medusa_onboard.links.modem.registry`; this module imports no driver.
"""

from __future__ import annotations

import asyncio
import logging
from abc import ABC, abstractmethod
from collections.abc import AsyncIterator, Callable, Coroutine
from dataclasses import dataclass, replace
from typing import Any

from medusa_onboard.common.clock import Clock
from medusa_onboard.links.modem.configs import ModemConfigBase

log = logging.getLogger(__name__)

BuildFn = Callable[..., bytes]
"""``build(t_tx)`` or ``build(t_tx, t_tx_modem)``: the packet to send, given the actual
transmit start on the vehicle clock [s] (and on the modem's own clock [s], when the driver
has one: :attr:`ModemDriver.modem_clock`)."""


# ---------------------------------------------------------------------- data
@dataclass(frozen=True, slots=True)
class ReceivedPacket:
    """A packet as the modem delivered it.

    t_rx_start   vehicle time [s] the acoustic reception started (what ranging uses)
    t_available  vehicle time [s] the driver had the whole packet
    data         the bytes (any content: garbage is passed on for the codec to count)
    t_rx_modem   the reception start on the receiving modem's own clock [s] (modem
                 microseconds / 1e6), or None for a modem without a clock of its own
    """

    t_rx_start: float
    t_available: float
    data: bytes
    t_rx_modem: float | None = None


@dataclass
class LinkReport:
    """Link state and counters (a snapshot: :meth:`ModemDriver.report` returns a copy).

    errors counts every error event (failed opens, lost ports, write/send failures,
    malformed input, dropped packets); ``tx_dropped`` and ``rx_dropped`` are the subsets
    of transmissions dropped (link down, build failed) and of received packets dropped
    because the consumer fell behind. ``reopens`` counts successful re-opens after a loss.
    """

    up: bool = False
    packets_in: int = 0
    packets_out: int = 0
    bytes_in: int = 0
    bytes_out: int = 0
    errors: int = 0
    reopens: int = 0
    last_error: str | None = None
    tx_dropped: int = 0
    rx_dropped: int = 0


# ---------------------------------------------------------------------- driver base
class ModemDriver(ABC):
    """Base of every modem driver: a received-packet stream, a link report and task care.

    Subclasses implement :meth:`open`, :meth:`close` and :meth:`send`, and hand received
    packets to :meth:`_received`. One consumer reads :meth:`packets` (or :meth:`ready`).
    """

    modem_clock: bool = False
    """True for a driver whose modem stamps sends and receives on its own clock (see the
    module docstring): ``send(..., t_send_modem=T)`` is honoured exactly."""

    def __init__(self, cfg: ModemConfigBase, clock: Clock) -> None:
        self.cfg = cfg
        self.clock = clock
        self._report = LinkReport()
        self._rxq: asyncio.Queue[ReceivedPacket | None] = asyncio.Queue(maxsize=cfg.rx_queue)
        self._closed = False
        self._tasks: set[asyncio.Task[Any]] = set()

    # ------------------------------------------------------------------ public API
    @abstractmethod
    async def open(self) -> None:
        """Start the driver. Never raises for a link problem: see :meth:`report`."""

    @abstractmethod
    async def close(self) -> None:
        """Stop the driver and release its resources; idempotent. Ends :meth:`packets`."""

    @abstractmethod
    async def send(self, t_send: float, build: BuildFn, *,
                   t_send_modem: float | None = None) -> None:
        """Schedule a transmission that must START at vehicle time ``t_send`` [s], or, on
        a driver with :attr:`modem_clock`, at modem time ``t_send_modem`` [s] when given
        (drivers without a clock ignore it).

        ``build(t_tx)`` (``build(t_tx, t_tx_modem)`` on a modem clock) is called at the
        moment of transmission with the actual start time and returns the bytes. Returns
        once handed over to the driver (not necessarily sent); a transmission the driver
        cannot make is dropped and counted.
        """

    def drain(self) -> int:
        """Lockstep SITL: read everything already waiting in the driver's socket now,
        without waiting, and send what is due; returns the number of reads. The daemon
        calls it at the start of each frame and after its transmissions, so that what a
        frame sees does not depend on the order the event loop runs tasks in. The base
        has nothing to read (hardware drivers are read by the event loop)."""
        return 0

    def packets(self) -> AsyncIterator[ReceivedPacket]:
        """Async stream of received packets, in arrival order; ends when the driver closes."""
        return self._iter_packets()

    def ready(self) -> list[ReceivedPacket]:
        """The packets received so far and not yet consumed, without waiting (they are
        removed from the :meth:`packets` stream). For lockstep shells."""
        out: list[ReceivedPacket] = []
        while not self._rxq.empty():
            pkt = self._rxq.get_nowait()
            if pkt is None:  # closed: keep the end marker for the stream
                self._rxq.put_nowait(None)
                break
            out.append(pkt)
        return out

    def report(self) -> LinkReport:
        """A copy of the link state and counters."""
        return replace(self._report)

    # ------------------------------------------------------------------ for subclasses
    async def _iter_packets(self) -> AsyncIterator[ReceivedPacket]:
        while True:
            pkt = await self._rxq.get()
            if pkt is None:
                self._rxq.put_nowait(None)  # let any other iterator end too
                return
            yield pkt

    def _received(self, t_rx_start: float, data: bytes, t_available: float | None = None,
                  t_rx_modem: float | None = None) -> None:
        """Queue a received packet (``t_available`` defaults to now; ``t_rx_modem``: the
        reception start on the modem's clock, drivers with :attr:`modem_clock` only)."""
        if self._closed:
            return
        if t_available is None:
            t_available = self.clock.now()
        rep = self._report
        rep.packets_in += 1
        rep.bytes_in += len(data)
        if self._rxq.full():
            self._rxq.get_nowait()
            rep.rx_dropped += 1
            self._error("receive queue full: oldest packet dropped", level=logging.DEBUG)
        self._rxq.put_nowait(ReceivedPacket(t_rx_start, t_available, bytes(data), t_rx_modem))

    def _sent(self, n_bytes: int) -> None:
        self._report.packets_out += 1
        self._report.bytes_out += n_bytes

    def _error(self, msg: str, level: int = logging.WARNING) -> None:
        """Count and log one error event."""
        self._report.errors += 1
        self._report.last_error = msg
        log.log(level, "%s: %s", type(self).__name__, msg)

    def _drop_tx(self, reason: str) -> None:
        self._report.tx_dropped += 1
        self._error(f"transmission dropped: {reason}")

    def _build(self, build: BuildFn, t_tx: float) -> bytes | None:
        """Call ``build(t_tx)``; a failure or an empty packet is dropped and counted."""
        try:
            data = bytes(build(t_tx))
        except Exception as e:  # a bug in the caller's builder must not kill the driver
            self._drop_tx(f"build({t_tx:.3f}) raised {type(e).__name__}: {e}")
            return None
        if not data:
            self._drop_tx("build returned no bytes")
            return None
        return data

    def _spawn(self, coro: Coroutine[Any, Any, Any], name: str) -> asyncio.Task[Any]:
        """Run a background task owned by the driver (cancelled by :meth:`_stop_tasks`);
        an exception escaping it is counted and logged, never raised."""
        task = asyncio.get_running_loop().create_task(coro, name=name)
        self._tasks.add(task)
        task.add_done_callback(self._task_done)
        return task

    def _task_done(self, task: asyncio.Task[Any]) -> None:
        self._tasks.discard(task)
        if not task.cancelled() and task.exception() is not None:
            exc = task.exception()
            self._error(f"task {task.get_name()} failed: {type(exc).__name__}: {exc}")

    async def _stop_tasks(self, timeout: float = 2.0) -> None:
        """Cancel the driver's tasks and wait for them, at most ``timeout`` seconds: a task
        stuck in the OS (a write to a device nobody reads) must not hang a close."""
        tasks = list(self._tasks)
        for t in tasks:
            t.cancel()
        if tasks:
            _, stuck = await asyncio.wait(tasks, timeout=timeout)
            for t in stuck:
                self._error(f"task {t.get_name()} did not stop within {timeout} s")
        self._tasks.clear()

    def _end_stream(self) -> None:
        """Mark the packet stream finished (after close)."""
        if self._rxq.full():
            self._rxq.get_nowait()
        self._rxq.put_nowait(None)


class ReopeningDriver(ModemDriver):
    """A driver whose device can vanish and come back (serial port, CAN bus): ``open``
    starts a supervisor task that opens the device and reopens it with back-off, and
    returns after its first attempt, with ``report().up`` telling whether it succeeded."""

    SUPERVISOR = "supervisor"  # task name

    def __init__(self, cfg: ModemConfigBase, clock: Clock) -> None:
        super().__init__(cfg, clock)
        self._opened = False
        self._first_attempt: asyncio.Event | None = None

    async def open(self) -> None:
        if self._opened or self._closed:
            return
        self._opened = True
        self._first_attempt = asyncio.Event()
        self._spawn(self._supervise(), self.SUPERVISOR)
        await self._first_attempt.wait()

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        await self._stop_tasks()
        await self._release()
        self._report.up = False
        self._end_stream()

    @abstractmethod
    async def _supervise(self) -> None:
        """Open the device, set ``_first_attempt`` after the first try, reopen on loss."""

    @abstractmethod
    async def _release(self) -> None:
        """Close the device (idempotent)."""
