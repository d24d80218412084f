"""The SITL acoustic modem: UDP on loopback to the world's acoustic channel.

Wire format, one datagram each, little-endian:

* vehicle -> world, hello: ``struct '<B'`` (sysid), or in a run with a token
  (:mod:`medusa_onboard.links.run_token`) ``'<BB16s'`` (0, sysid, token): the world then
  takes a hello only with the run's token, and transmissions only from the address of
  one. Sent on open and every ``hello_interval`` (real seconds) until the world answers;
  it tells the world where we
  are before we ever transmit.
* vehicle -> world, timed transmission: ``struct '<Bd'`` (sysid, t_send) + frame bytes.
* world -> vehicle, delivery: ``struct '<dd'`` (t_rx_start, t_deliver) + frame bytes.
  The same header with no frame is the world's *welcome*, its answer to a hello.

Timed sends. The world owns time (lockstep): the vehicle's clock only moves on sensor
frames, ``frame_period`` apart. A transmission is handed to the world at the last step
not after its start: as soon as ``clock.now() + frame_period > t_send`` (1 ns slack for
floating-point step grids), at once if that already holds, calling ``build(t_send)``
(``build(now)`` if ``t_send`` has passed). The world then starts it at exactly
``t_send``. The check runs when :meth:`SimulatedModem.send` is called, on every
:meth:`SimulatedModem.drain`, and in a task woken by the clock.

Determinism recipe for a lockstep shell, on each sensor frame at ``t_k``:
``clock.advance(t_k); modem.drain(); packets = modem.ready()``, feed the core, answer the
world. ``drain`` reads every datagram already in the socket (the world sends a step's
deliveries before its sensor frame) and sends every transmission that has become due, so
nothing depends on the order in which the event loop runs tasks.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import struct

from medusa_onboard.common.clock import Clock
from medusa_onboard.links.datagram import DatagramEndpoint
from medusa_onboard.links.modem.base import BuildFn, ModemDriver
from medusa_onboard.links.modem.configs import SimulatedModemConfig
from medusa_onboard.links.run_token import TOKEN_LEN, run_token

log = logging.getLogger(__name__)

HELLO = struct.Struct("<B")  # sysid
TOKEN_HELLO = struct.Struct(f"<BB{TOKEN_LEN}s")  # 0, sysid, token


def hello_datagram(sysid: int, token: bytes | None) -> bytes:
    """The hello of vehicle ``sysid``: ``'<B'`` sysid without a token, else a 0 byte (no
    transmission has sysid 0), the sysid and the token."""
    return HELLO.pack(sysid) if token is None else TOKEN_HELLO.pack(0, sysid, token)
TX_HEADER = struct.Struct("<Bd")  # sysid, t_send [s]
RX_HEADER = struct.Struct("<dd")  # t_rx_start [s], t_deliver [s]
_SLACK = 1e-9  # s: lockstep step times are sums of floats


class SimulatedModem(ModemDriver):
    """Modem of one simulated vehicle (``sysid``) talking to ``sitl.multiprocess.acoustic_link``."""

    cfg: SimulatedModemConfig

    def __init__(self, cfg: SimulatedModemConfig, clock: Clock, sysid: int) -> None:
        super().__init__(cfg, clock)
        if not 1 <= sysid <= 255:
            raise ValueError(f"sysid must be in 1..255, got {sysid}")
        self.sysid = sysid
        self._udp: DatagramEndpoint | None = None
        self._pending: list[tuple[float, int, BuildFn]] = []  # (t_send, order, build)
        self._order = 0
        self._welcomed = False

    @property
    def local_address(self) -> tuple[str, int] | None:
        """(host, port) of our UDP socket once open."""
        return None if self._udp is None else self._udp.local_address

    # ------------------------------------------------------------------ lifecycle
    async def open(self) -> None:
        """Bind the UDP socket, connect it to the world and say hello. Never raises for a
        socket problem (counted; ``report().up`` stays false)."""
        if self._udp is not None or self._closed:
            return
        cfg = self.cfg
        udp = DatagramEndpoint(("127.0.0.1", cfg.local_port), name="simulated modem",
                               peer=(cfg.world_host, cfg.world_port))
        try:
            udp.open()
        except OSError as e:
            self._error(f"cannot open UDP to {cfg.world_host}:{cfg.world_port}: {e}")
            return
        self._udp = udp
        asyncio.get_running_loop().add_reader(udp.fileno(), self.drain)
        self._spawn(self._hello_loop(), "sim-modem-hello")

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        await self._stop_tasks()
        udp, self._udp = self._udp, None
        if udp is not None:
            with contextlib.suppress(Exception):
                asyncio.get_running_loop().remove_reader(udp.fileno())
            udp.close()
        self._pending.clear()
        self._report.up = False
        self._end_stream()

    async def _hello_loop(self) -> None:
        try:
            hello = hello_datagram(self.sysid, run_token())
        except ValueError as e:
            self._error(str(e))
            return
        while not self._welcomed and self._udp is not None:
            self._sendto(hello, count=False)
            await asyncio.sleep(self.cfg.hello_interval)

    # ------------------------------------------------------------------ I/O
    def _sendto(self, datagram: bytes, count: bool = True) -> bool:
        udp = self._udp
        if udp is None:
            return False
        if udp.send(datagram):
            return True
        if count:  # ConnectionRefused (world not up yet), buffer full
            self._error(f"send to world failed: {udp.last_error}")
        return False

    def drain(self) -> int:
        """Read every datagram waiting in the socket now and send every transmission
        that is due; returns the number of datagrams read. Called by the event loop when
        the socket is readable, and by a lockstep shell on each step (see module doc)."""
        udp = self._udp
        n = 0
        if udp is not None:
            errors0 = udp.receive_errors
            for data, _ in udp.datagrams():
                n += 1
                self._on_datagram(data)
            if udp.receive_errors != errors0 and self._welcomed:  # ICMP from an earlier send
                self._error(f"receive from world failed: {udp.last_error}", level=logging.DEBUG)
        self._service()
        return n

    def _on_datagram(self, data: bytes) -> None:
        if len(data) < RX_HEADER.size:
            self._error(f"malformed datagram from the world ({len(data)} bytes)")
            return
        t_rx_start, t_deliver = RX_HEADER.unpack_from(data)
        if len(data) == RX_HEADER.size:  # welcome
            if not self._welcomed:
                log.info("simulated modem %d: world at %s:%d answered", self.sysid,
                         self.cfg.world_host, self.cfg.world_port)
            self._welcomed = True
            self._report.up = True
            return
        if not (math.isfinite(t_rx_start) and math.isfinite(t_deliver)):
            self._error("datagram from the world with non-finite times")
            return
        self._welcomed = True
        self._report.up = True
        self._received(t_rx_start, data[RX_HEADER.size :], t_available=t_deliver)

    # ------------------------------------------------------------------ transmit
    def _due(self, t_send: float, now: float) -> bool:
        return now > t_send + _SLACK - self.cfg.frame_period

    async def send(self, t_send: float, build: BuildFn, *,
                   t_send_modem: float | None = None) -> None:
        """Hand over a transmission starting at ``t_send`` [s, simulated time]: sent at
        once if due (see module doc), else when the clock gets there."""
        if self._closed or self._udp is None:
            self._drop_tx("modem not open")
            return
        if not math.isfinite(t_send):
            self._drop_tx(f"non-finite t_send {t_send!r}")
            return
        order = self._order
        self._order += 1
        self._pending.append((t_send, order, build))
        self._pending.sort(key=lambda p: (p[0], p[1]))
        self._service()
        if any(p[1] == order for p in self._pending):  # not due yet
            self._spawn(self._wake_at(t_send), "sim-modem-tx")

    async def _wake_at(self, t_send: float) -> None:
        target = t_send + _SLACK - self.cfg.frame_period
        await self.clock.sleep_until(math.nextafter(target, math.inf))
        self._service()

    def _service(self) -> None:
        """Send every pending transmission that is due, earliest first."""
        if not self._pending:
            return
        now = self.clock.now()
        while self._pending and self._due(self._pending[0][0], now):
            t_send, _, build = self._pending.pop(0)
            t_tx = t_send if t_send >= now else now
            data = self._build(build, t_tx)
            if data is None:
                continue
            if self._sendto(TX_HEADER.pack(self.sysid, t_tx) + data):
                self._sent(len(data))
            else:
                self._report.tx_dropped += 1
