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

Configuration is a pydantic discriminated union over ``kind``: :data:`ModemConfig` is one
of :class:`SimulatedModemConfig`, :class:`SerialModemConfig`, :class:`CanModemConfig`.
The vehicle's MAVLink system id is not part of a modem config (it is a vehicle setting,
kept in one place); the package's factory, :func:`medusa_onboard.links.modem.make_driver`,
takes it as an argument. This module sits below the drivers and imports none of them.
"""

from __future__ import annotations

import asyncio
import logging
from abc import ABC, abstractmethod
from collections.abc import AsyncIterator, Callable, Coroutine
from dataclasses import dataclass, replace
from typing import Annotated, Any, Literal

from pydantic import Field, TypeAdapter, model_validator

from medusa_onboard.common.backoff import ReopenConfig
from medusa_onboard.common.clock import Clock
from medusa_onboard.common.config import Model

log = logging.getLogger(__name__)

BuildFn = Callable[[float], bytes]
"""``build(t_tx)``: the packet to send, given the actual transmit start time [s]."""


# ---------------------------------------------------------------------- configuration
class ModemConfigBase(Model):
    """Settings shared by every driver."""

    rx_queue: int = Field(
        64, ge=1, le=100_000, description="received packets buffered for the consumer; "
        "when full the oldest is dropped (counted in LinkReport.rx_dropped)"
    )


class SimulatedModemConfig(ModemConfigBase):
    """SITL modem: UDP on loopback to the world's acoustic channel (see ``simulated.py``)."""

    kind: Literal["simulated"] = "simulated"
    world_host: Literal["127.0.0.1"] = Field(
        "127.0.0.1", description="the world's acoustic endpoint: loopback only"
    )
    world_port: int = Field(
        ..., ge=1, le=65535, description="UDP port of the world's AcousticLinkServer "
        "(no default: derived from the run's base port)"
    )
    local_port: int = Field(0, ge=0, le=65535, description="our UDP port; 0 = ephemeral")
    frame_period: float = Field(
        0.1, gt=0.0, description="lockstep sensor period [s]: a transmission is handed to "
        "the world at the last step not after its start time"
    )
    hello_interval: float = Field(
        0.5, gt=0.0, description="real seconds between hellos until the world answers"
    )


class SerialModemConfig(ModemConfigBase, ReopenConfig):
    """Transparent acoustic modem on a serial port (see ``serial.py``)."""

    kind: Literal["serial"] = "serial"
    port: str = Field("/dev/ttyUSB0", min_length=1, description="serial device path")
    baudrate: int = Field(9600, gt=0, description="serial line rate [bit/s]")
    bit_rate: float = Field(
        500.0, gt=0.0, description="acoustic bit rate [bit/s] (default: the simulated "
        "channel's); transmit pacing and the default inter-byte gap follow from it"
    )
    inter_byte_gap: float | None = Field(
        None, gt=0.0, description="silence that ends a received packet [s]; default "
        "max(20 ms, 3 byte-times at bit_rate)"
    )
    rx_latency: float = Field(
        0.0, ge=0.0, le=10.0, description="modem delay from acoustic reception start to "
        "its first byte on the serial line [s]; t_rx_start = t_first_byte - rx_latency"
    )
    tx_latency: float = Field(
        0.0, ge=0.0, le=10.0, description="modem delay from the first byte written to "
        "the acoustic transmission start [s]; writing starts this much before t_send"
    )
    tx_buffer: int = Field(
        1, ge=1, le=4096, description="bytes the driver may write ahead of the modem's "
        "acoustic output (the modem's input buffer)"
    )

    @property
    def byte_time(self) -> float:
        """Acoustic airtime of one byte [s]."""
        return 8.0 / self.bit_rate

    @property
    def gap(self) -> float:
        """Effective inter-byte gap that ends a received packet [s]."""
        if self.inter_byte_gap is not None:
            return self.inter_byte_gap
        return max(0.02, 3.0 * self.byte_time)


BusKwarg = str | int | float | bool


class CanModemConfig(ModemConfigBase, ReopenConfig):
    """Modem behind a CAN bus, packets carried with ISO-TP (see ``can.py``)."""

    kind: Literal["can"] = "can"
    interface: str = Field("socketcan", min_length=1, description="python-can interface")
    channel: str = Field("can0", min_length=1, description="python-can channel")
    bus_kwargs: dict[str, BusKwarg] = Field(
        default_factory=dict, description="extra keyword arguments for can.Bus"
    )
    txid: int = Field(0x100, ge=0, le=0x7FF, description="ISO-TP id we send on (11-bit)")
    rxid: int = Field(0x101, ge=0, le=0x7FF, description="ISO-TP id we receive (11-bit)")
    stmin: int = Field(
        0, ge=0, le=127, description="ISO-TP separation time we ask of the sender [ms]"
    )
    blocksize: int = Field(8, ge=0, le=255, description="ISO-TP block size we ask for")
    tx_padding: int | None = Field(None, ge=0, le=255, description="pad CAN frames to 8")
    isotp_timeout: float = Field(
        1.0, gt=0.0, le=60.0, description="ISO-TP flow-control and consecutive-frame timeout [s]"
    )
    rx_latency: float = Field(
        0.0, ge=0.0, le=10.0, description="modem delay from acoustic reception start to "
        "the first CAN frame of the packet [s]"
    )
    tx_latency: float = Field(
        0.0, ge=0.0, le=10.0, description="modem delay from handing over a packet to the "
        "acoustic transmission start [s]"
    )
    use_bus_timestamps: bool = Field(
        True, description="date frames by the interface's timestamp (else by arrival in "
        "the driver)"
    )
    max_timestamp_age: float = Field(
        1.0, gt=0.0, description="bus timestamps older than this (or in the future) are "
        "distrusted and the arrival time is used [s]"
    )
    @model_validator(mode="after")
    def _check(self) -> CanModemConfig:
        if self.txid == self.rxid:
            raise ValueError("txid and rxid must differ")
        if self.interface == "udp_multicast" and self.bus_kwargs.get("hop_limit", 0) != 0:
            raise ValueError(
                "udp_multicast is for tests on one machine: hop_limit must be 0 so that no "
                "frame leaves the host"
            )
        return self


ModemConfig = Annotated[
    SimulatedModemConfig | SerialModemConfig | CanModemConfig, Field(discriminator="kind")
]
"""Any modem config, chosen by its ``kind`` field (use as a pydantic field type)."""

_MODEM_CONFIG_ADAPTER: TypeAdapter[Any] = TypeAdapter(ModemConfig)


def parse_modem_config(
    data: dict[str, Any],
) -> SimulatedModemConfig | SerialModemConfig | CanModemConfig:
    """Validate a modem config dict (e.g. a TOML table) into the model its ``kind`` names.

    Raises pydantic.ValidationError (wrap with ``config.validate`` for file/key messages).
    """
    return _MODEM_CONFIG_ADAPTER.validate_python(data)


# ---------------------------------------------------------------------- data
@dataclass(frozen=True, slots=True)
class ReceivedPacket:
    """A packet as the modem delivered it.

    t_rx_start   vehicle time [s] the acoustic reception started (what ranging uses)
    t_available  vehicle time [s] the driver had the whole packet
    data         the bytes (any content: garbage is passed on for the codec to count)
    """

    t_rx_start: float
    t_available: float
    data: bytes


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
    async def send(self, t_send: float, build: BuildFn) -> None:
        """Schedule a transmission that must START at vehicle time ``t_send`` [s].

        ``build(t_tx)`` is called at the moment of transmission with the actual start time
        and returns the bytes. Returns once handed over to the driver (not necessarily
        sent); a transmission the driver cannot make is dropped and counted.
        """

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

    def _received(self, t_rx_start: float, data: bytes, t_available: float | None = None) -> None:
        """Queue a received packet (``t_available`` defaults to now)."""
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
        self._rxq.put_nowait(ReceivedPacket(t_rx_start, t_available, bytes(data)))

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
