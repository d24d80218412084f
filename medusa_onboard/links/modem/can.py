"""Acoustic modem behind a CAN bus: packets carried with ISO-TP (python-can + can-isotp).

Bus: ``can.Bus(interface=cfg.interface, channel=cfg.channel, **cfg.bus_kwargs)``, any
python-can interface (hardware: ``socketcan`` and friends; tests: ``virtual`` within one
process, ``udp_multicast`` across processes). For ``udp_multicast`` use
:data:`LOOPBACK_MULTICAST_GROUP` as the channel: the driver forces ``hop_limit=0`` (the
config rejects anything else), so the kernel loops every frame back to this host's
members and never puts one on a wire. python-can's defaults are not loopback-safe: its
IPv6 group ``ff15:...`` has *site-local* scope and its hop limit 1 sends frames onto the
local network.

ISO-TP: normal 11-bit addressing, ``txid``/``rxid`` from the config. The stack is
``isotp.TransportLayerLogic`` driven from the event loop: a ``can.Notifier`` (with the
loop) hands frames to the driver, which runs the ISO-TP state machine on each frame and
whenever its timers are due. This fits asyncio better than ``NotifierBasedCanStack``,
which adds two threads and blocking queues, and it lets the driver see the CAN frame that
starts each packet (the single frame or first frame the stack consumed last before it
completed the packet), which the threaded stacks hide.

Receive time: ``t_rx_start`` = vehicle time of the packet's first CAN frame minus
``rx_latency``. python-can stamps frames in ``time.time()`` seconds (kernel or interface
time stamps); the driver maps one to the vehicle clock by its age: when the frame is
handed to the driver it reads ``clock.now()`` and ``time.time()`` together, and
``t_first = clock_now - (wall_now - msg.timestamp)``. Only a short wall-clock interval is
used, so a constant offset between the clocks cancels. A time stamp in the future or
older than ``max_timestamp_age`` (an interface with its own time base) is distrusted and
the arrival time in the driver is used instead (as with ``use_bus_timestamps = false``).

Transmit: a transmission waits until ``t_send - tx_latency``, builds its payload with
``t_tx = now + tx_latency`` and hands it to ISO-TP; the modem's flow control paces the
frames. A bus that fails (the notifier's reader dies, the bus cannot be created) is shut
down and reopened with exponential back-off, never raising out of the driver.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import queue
import time
from collections import deque
from typing import Any

import can
import isotp

from medusa_onboard.common.clock import Clock
from medusa_onboard.links.modem.base import BuildFn, ReopeningDriver
from medusa_onboard.links.modem.configs import CanModemConfig

log = logging.getLogger(__name__)

LOOPBACK_MULTICAST_GROUP = "ff11::4d45:4455:5341"
"""IPv6 multicast group of interface-local scope for ``udp_multicast`` buses on one host."""

_SF, _FF = 0, 1  # ISO-TP PCI types that start a packet


class _Listener(can.Listener):
    """Runs in the event loop thread (the notifier is given the loop)."""

    def __init__(self, driver: CanModem) -> None:
        self.driver = driver

    def on_message_received(self, msg: can.Message) -> None:
        self.driver._on_frame(msg)

    def on_error(self, exc: Exception) -> None:
        self.driver._on_bus_error(exc)

    def stop(self) -> None:
        pass


class CanModem(ReopeningDriver):
    """Driver for an acoustic modem reached over CAN with ISO-TP (see module docstring)."""

    cfg: CanModemConfig

    def __init__(self, cfg: CanModemConfig, clock: Clock) -> None:
        super().__init__(cfg, clock)
        self._bus: can.BusABC | None = None
        self._notifier: can.Notifier | None = None
        self._logic: isotp.TransportLayerLogic | None = None
        self._frames: deque[tuple[can.Message, float]] = deque()  # (frame, vehicle time)
        self._wake = asyncio.Event()
        self._failed: asyncio.Event | None = None
        self._start_t = 0.0  # vehicle time of the latest SF/FF fed to the stack
        self._tx_lock = asyncio.Lock()

    # ------------------------------------------------------------------ lifecycle
    async def _release(self) -> None:
        self._close_bus()

    def _bus_kwargs(self) -> dict[str, Any]:
        kw: dict[str, Any] = dict(self.cfg.bus_kwargs)
        if self.cfg.interface == "udp_multicast":
            kw["hop_limit"] = 0  # never leave this host
        return kw

    def _open_bus(self) -> None:
        cfg = self.cfg
        loop = asyncio.get_running_loop()
        bus = can.Bus(interface=cfg.interface, channel=cfg.channel, **self._bus_kwargs())
        try:
            mode = isotp.AddressingMode.Normal_11bits
            address = isotp.Address(mode, txid=cfg.txid, rxid=cfg.rxid)
            timeout_ms = int(cfg.isotp_timeout * 1000)
            params: dict[str, Any] = {
                "stmin": cfg.stmin,
                "blocksize": cfg.blocksize,
                "tx_padding": cfg.tx_padding,
                "rx_flowcontrol_timeout": timeout_ms,
                "rx_consecutive_frame_timeout": timeout_ms,
            }
            self._logic = isotp.TransportLayerLogic(
                rxfn=self._rxfn,
                txfn=self._txfn,
                address=address,
                error_handler=self._on_isotp_error,
                params=params,
            )
            self._frames.clear()
            # short reader timeout: a thread-based reader notices stop() within it
            self._notifier = can.Notifier(bus, [_Listener(self)], timeout=0.05, loop=loop)
        except Exception:
            bus.shutdown()
            raise
        self._bus = bus

    def _close_bus(self) -> None:
        notifier, bus = self._notifier, self._bus
        self._notifier = self._bus = None
        self._logic = None
        self._frames.clear()
        if notifier is not None:
            try:
                notifier.stop(timeout=2.0)
            except Exception as e:
                log.debug("notifier stop: %s", e)
        if bus is not None:
            try:
                bus.shutdown()
            except Exception as e:
                log.debug("bus shutdown: %s", e)

    async def _supervise(self) -> None:
        backoff = self.cfg.backoff()
        ever_opened = False
        attempted = self._first_attempt
        assert attempted is not None
        while not self._closed:
            self._failed = asyncio.Event()
            try:
                self._open_bus()
            except Exception as e:  # CanError, OSError, ImportError, ValueError
                self._error(f"cannot open CAN {self.cfg.interface}:{self.cfg.channel}: {e}")
                attempted.set()
                await asyncio.sleep(backoff.next())
                continue
            if ever_opened:
                self._report.reopens += 1
            ever_opened = True
            backoff.reset()
            self._report.up = True
            attempted.set()
            pump = asyncio.get_running_loop().create_task(self._pump(), name="can-isotp")
            try:
                await self._failed.wait()
            finally:
                pump.cancel()
                with contextlib.suppress(BaseException):
                    await pump
                self._report.up = False
                self._close_bus()
            await asyncio.sleep(backoff.next())

    def _on_bus_error(self, exc: Exception) -> None:
        self._error(f"CAN bus failed: {type(exc).__name__}: {exc}")
        if self._failed is not None:
            self._failed.set()

    def _on_isotp_error(self, exc: Exception) -> None:
        self._error(f"ISO-TP: {type(exc).__name__}: {exc}", level=logging.INFO)

    # ------------------------------------------------------------------ ISO-TP plumbing
    def _on_frame(self, msg: can.Message) -> None:
        """A CAN frame from the notifier (event loop thread): keep ours, date it."""
        if (
            msg.arbitration_id != self.cfg.rxid
            or msg.is_extended_id
            or msg.is_error_frame
            or msg.is_remote_frame
        ):
            return
        now = self.clock.now()
        t = now
        if self.cfg.use_bus_timestamps and msg.timestamp:
            age = time.time() - msg.timestamp
            if -1e-3 <= age <= self.cfg.max_timestamp_age:
                t = now - max(0.0, age)
        self._frames.append((msg, t))
        self._wake.set()

    def _rxfn(self, timeout: float = 0.0) -> isotp.CanMessage | None:
        """Non-blocking receive for the ISO-TP stack; notes when each packet started."""
        self._harvest()  # packets completed by the previous frame
        if not self._frames:
            return None
        msg, t = self._frames.popleft()
        data = bytes(msg.data)
        if data and data[0] >> 4 in (_SF, _FF):
            self._start_t = t
        return isotp.CanMessage(
            arbitration_id=msg.arbitration_id,
            dlc=msg.dlc,
            data=data,
            extended_id=msg.is_extended_id,
            is_fd=msg.is_fd,
            bitrate_switch=msg.bitrate_switch,
        )

    def _txfn(self, m: isotp.CanMessage) -> None:
        bus = self._bus
        if bus is None:
            return
        frame = can.Message(
            arbitration_id=m.arbitration_id,
            data=m.data,
            is_extended_id=m.is_extended_id,
            is_fd=m.is_fd,
            bitrate_switch=m.bitrate_switch,
        )
        try:
            bus.send(frame, timeout=0.1)
        except Exception as e:  # CanError: buffer full, bus off, closed
            self._error(f"CAN send failed: {e}")

    def _harvest(self) -> None:
        """Packets the stack has completed: each started at the last SF/FF it consumed."""
        logic = self._logic
        if logic is None:
            return
        while True:
            try:
                data = logic.rx_queue.get_nowait()
            except queue.Empty:
                return
            self._received(self._start_t - self.cfg.rx_latency, bytes(data))

    def _process(self) -> None:
        logic = self._logic
        if logic is None:
            return
        try:
            logic.process()
        except Exception as e:  # defensive: a stack bug must not stop the pump
            self._error(f"ISO-TP process failed: {type(e).__name__}: {e}")
        self._harvest()

    def _idle_wait(self) -> float | None:
        """How long the pump may wait for a frame: None = until one comes."""
        logic = self._logic
        if logic is None:
            return None
        delay = logic.next_cf_delay()
        if delay is not None:
            return delay
        if logic.transmitting() or logic.is_rx_active():
            return 0.005  # timeouts are checked on each process()
        return None

    async def _pump(self) -> None:
        while True:
            self._wake.clear()
            self._process()
            wait = self._idle_wait()
            if wait is None:
                await self._wake.wait()
            elif wait <= 0.0:
                await asyncio.sleep(0)
            else:
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self._wake.wait(), wait)

    # ------------------------------------------------------------------ transmit
    async def send(self, t_send: float, build: BuildFn, *,
                   t_send_modem: float | None = None) -> None:
        """Schedule a transmission starting at ``t_send`` [s, vehicle clock]; returns at
        once. Dropped (and counted) if the bus is down when it is due."""
        if self._closed:
            self._drop_tx("driver closed")
            return
        self._spawn(self._transmit(t_send, build), "can-tx")

    async def _transmit(self, t_send: float, build: BuildFn) -> None:
        cfg = self.cfg
        await self.clock.sleep_until(t_send - cfg.tx_latency)
        async with self._tx_lock:
            logic = self._logic
            if logic is None or not self._report.up:
                self._drop_tx("CAN bus is down")
                return
            data = self._build(build, self.clock.now() + cfg.tx_latency)
            if data is None:
                return
            try:
                logic.send(data)
            except Exception as e:  # queue full, too long for ISO-TP
                self._drop_tx(f"ISO-TP refused the packet: {e}")
                return
            self._sent(len(data))
            self._wake.set()
