"""Transparent acoustic modem on a serial port (pyserial-asyncio-fast).

Receive. The modem writes what it demodulates to the serial line. Bytes are split into
packets by :class:`MavlinkPacketizer`: MAVLink 2 framing (start marker 0xFD, length byte
-> frame length) and the inter-byte gap; every byte ends up in exactly one packet, garbage
included (the codec counts it). A packet is dated by its first byte:
``t_rx_start = t_first_byte - rx_latency`` on the vehicle clock, where ``t_first_byte`` is
``clock.now()`` when the read that brought that byte returned (all bytes of one read
share its time; the OS hands them over within a millisecond of arrival).

Transmit. A transmission waits until ``t_send - tx_latency``, calls ``build(t_tx)`` with
``t_tx = now + tx_latency`` (the acoustic start), then writes paced to the acoustic
``bit_rate``: byte ``i`` is written once the modem has sent byte ``i - tx_buffer``, so its
small buffer never overflows. The modem is half duplex: a transmission holds the line for
its whole airtime; one due meanwhile starts late, and is built with its real start time.

Port loss (unplugged, EIO, permission lost): the port is closed and reopened with
exponential back-off (``reopen_initial`` doubling to ``reopen_max``), never raising out of
the driver; ``report().up`` is false meanwhile, successful re-opens are counted in
``reopens``, and transmissions due while down are dropped (``tx_dropped``).

Timers: the gap detector and the back-off run on the event loop's clock (real time: the
serial line is physical); time stamps and transmit times use the vehicle clock.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math

import serial_asyncio_fast

from medusa_onboard.common.clock import Clock
from medusa_onboard.dialect import medusa as _dialect
from medusa_onboard.links.modem.base import BuildFn, ReopeningDriver
from medusa_onboard.links.modem.configs import SerialModemConfig

log = logging.getLogger(__name__)

_STX = 0xFD
_HEADER_LEN = 10
_CRC_LEN = 2
_SIGNATURE_LEN = 13
_MAX_FRAME = _HEADER_LEN + 255 + _CRC_LEN + _SIGNATURE_LEN  # 280 bytes
_KNOWN_MSGIDS = frozenset(_dialect.mavlink_map)


class MavlinkPacketizer:
    """Splits a received byte stream into packets (pure: times are arguments).

    A packet is one MAVLink 2 frame (by its length byte), or a run of bytes that is not a
    frame (garbage, a truncated frame). A frame candidate is a 0xFD marker with valid
    incompatibility flags (0 or signed) and, once 10 bytes are in, a message id of the
    dialect; anything else is garbage. :meth:`flush` (called on an inter-byte gap) ends
    whatever is pending as one packet. Packets come out in order, and their concatenation
    is exactly the input. Times are those of each packet's first byte.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._stamps: list[tuple[int, float]] = []  # (buffer offset, time) of each chunk

    @property
    def pending(self) -> int:
        """Bytes received but not yet in a packet."""
        return len(self._buf)

    def feed(self, data: bytes, t: float) -> list[tuple[float, bytes]]:
        """Add bytes received at time ``t``; return the packets completed, as
        (time of first byte, bytes)."""
        if not data:
            return []
        self._stamps.append((len(self._buf), t))
        self._buf += data
        return self._split(final=False)

    def flush(self) -> list[tuple[float, bytes]]:
        """End the pending bytes (if any) as packets: called when the line falls silent."""
        return self._split(final=True)

    def _time_at(self, offset: int) -> float:
        t = self._stamps[0][1]
        for off, ts in self._stamps:
            if off > offset:
                break
            t = ts
        return t

    def _split(self, final: bool) -> list[tuple[float, bytes]]:
        buf = self._buf
        n = len(buf)
        out: list[tuple[float, bytes]] = []
        pos = 0
        garbage: int | None = None  # start of a run of non-frame bytes
        while pos < n:
            if buf[pos] != _STX:
                if garbage is None:
                    garbage = pos
                j = buf.find(_STX, pos)
                pos = n if j < 0 else j
                continue
            avail = n - pos
            if avail < 3:
                break  # cannot judge the candidate yet
            flags = buf[pos + 2]
            frame_len = _HEADER_LEN + buf[pos + 1] + _CRC_LEN + (_SIGNATURE_LEN if flags else 0)
            plausible = not flags & ~1
            if plausible and avail >= _HEADER_LEN:
                msgid = buf[pos + 7] | buf[pos + 8] << 8 | buf[pos + 9] << 16
                plausible = msgid in _KNOWN_MSGIDS
            if not plausible:  # the marker is an ordinary garbage byte
                if garbage is None:
                    garbage = pos
                pos += 1
                continue
            if avail < frame_len:
                break  # a frame still arriving
            if garbage is not None:
                out.append((self._time_at(garbage), bytes(buf[garbage:pos])))
                garbage = None
            out.append((self._time_at(pos), bytes(buf[pos : pos + frame_len])))
            pos += frame_len
        # bytes from `keep` on are pending
        if garbage is not None and pos < n:  # garbage followed by a frame candidate
            out.append((self._time_at(garbage), bytes(buf[garbage:pos])))
            garbage = None
        keep = pos if garbage is None else garbage
        if keep < n and (final or n - keep > _MAX_FRAME):
            out.append((self._time_at(keep), bytes(buf[keep:])))
            keep = n
        if keep:
            del buf[:keep]
            stamps = self._stamps
            i = 0
            while i + 1 < len(stamps) and stamps[i + 1][0] <= keep:
                i += 1
            self._stamps = [(max(0, off - keep), ts) for off, ts in stamps[i:]] if buf else []
        return out



_CLOSE_WAIT = 10.0  # [s] for the transport's close (its flush waits for the line)

class _Protocol(asyncio.Protocol):
    def __init__(self, driver: SerialModem) -> None:
        self.driver = driver
        self.lost: asyncio.Future[Exception | None] = asyncio.get_running_loop().create_future()

    def data_received(self, data: bytes) -> None:
        self.driver._on_bytes(data)

    def connection_lost(self, exc: Exception | None) -> None:
        if not self.lost.done():
            self.lost.set_result(exc)


class SerialModem(ReopeningDriver):
    """Driver for a transparent acoustic modem on a serial port (see module docstring)."""

    cfg: SerialModemConfig

    def __init__(self, cfg: SerialModemConfig, clock: Clock) -> None:
        super().__init__(cfg, clock)
        self._packetizer = MavlinkPacketizer()
        self._transport: asyncio.Transport | None = None
        self._protocol: _Protocol | None = None
        self._tx_lock = asyncio.Lock()
        self._last_rx = 0.0  # loop time of the last received chunk
        self._gap_timer: asyncio.TimerHandle | None = None

    # ------------------------------------------------------------------ lifecycle
    async def _release(self) -> None:
        await self._close_port()

    async def _close_port(self) -> None:
        tr, proto = self._transport, self._protocol
        self._transport = self._protocol = None
        if self._gap_timer is not None:
            self._gap_timer.cancel()
            self._gap_timer = None
        if tr is not None and proto is not None:
            tr.close()  # flushes, then closes the port in an executor, then connection_lost
            # no abort() after it: a second close of the same serial object would close its
            # fd number again, by then perhaps a port opened since (seen under load: the
            # next open failed with EBADF); a close slower than this goes on by itself
            with contextlib.suppress(TimeoutError, asyncio.CancelledError):
                await asyncio.wait_for(asyncio.shield(proto.lost), _CLOSE_WAIT)
        self._flush_rx()

    async def _supervise(self) -> None:
        loop = asyncio.get_running_loop()
        backoff = self.cfg.backoff()
        ever_opened = False
        attempted = self._first_attempt
        assert attempted is not None
        while not self._closed:
            try:
                proto = _Protocol(self)
                tr, _ = await serial_asyncio_fast.create_serial_connection(
                    loop, lambda p=proto: p, self.cfg.port, baudrate=self.cfg.baudrate
                )
            except Exception as e:  # SerialException, OSError (ENOENT, EACCES), ValueError
                self._error(f"cannot open {self.cfg.port}: {e}")
                attempted.set()
                await asyncio.sleep(backoff.next())
                continue
            self._transport, self._protocol = tr, proto
            self._last_rx = loop.time()
            if ever_opened:
                self._report.reopens += 1
                log.info("serial modem: %s reopened", self.cfg.port)
            ever_opened = True
            backoff.reset()
            self._report.up = True
            attempted.set()
            exc = await proto.lost
            self._report.up = False
            if self._protocol is proto:  # lost by itself, not closed by us
                self._transport = self._protocol = None
                self._flush_rx()
                self._error(f"lost {self.cfg.port}: {exc}")
                await asyncio.sleep(backoff.next())

    # ------------------------------------------------------------------ receive
    def _on_bytes(self, data: bytes) -> None:
        loop = asyncio.get_running_loop()
        now_loop = loop.time()
        if self._packetizer.pending and now_loop - self._last_rx > self.cfg.gap:
            self._flush_rx()  # the timer has not fired yet, but the gap is there
        self._last_rx = now_loop
        self._deliver(self._packetizer.feed(data, self.clock.now()))
        if self._packetizer.pending and self._gap_timer is None:
            self._gap_timer = loop.call_later(self.cfg.gap, self._on_gap_timer)

    def _on_gap_timer(self) -> None:
        self._gap_timer = None
        if not self._packetizer.pending:
            return
        loop = asyncio.get_running_loop()
        remaining = self._last_rx + self.cfg.gap - loop.time()
        if remaining > 1e-4:
            self._gap_timer = loop.call_later(remaining, self._on_gap_timer)
        else:
            self._flush_rx()

    def _flush_rx(self) -> None:
        self._deliver(self._packetizer.flush())

    def _deliver(self, packets: list[tuple[float, bytes]]) -> None:
        lat = self.cfg.rx_latency
        for t_first, data in packets:
            self._received(t_first - lat, data)

    # ------------------------------------------------------------------ transmit
    async def send(self, t_send: float, build: BuildFn, *,
                   t_send_modem: float | None = None) -> None:
        """Schedule a transmission starting at ``t_send`` [s, vehicle clock]; returns at
        once. Dropped (and counted) if the port is down when it is due."""
        if self._closed:
            self._drop_tx("driver closed")
            return
        self._spawn(self._transmit(t_send, build), "serial-tx")

    async def _transmit(self, t_send: float, build: BuildFn) -> None:
        cfg = self.cfg
        await self.clock.sleep_until(t_send - cfg.tx_latency)
        async with self._tx_lock:
            tr = self._transport
            if tr is None or tr.is_closing():
                self._drop_tx(f"{cfg.port} is down")
                return
            t0 = self.clock.now()
            data = self._build(build, t0 + cfg.tx_latency)
            if data is None:
                return
            if await self._write_paced(tr, data, t0):
                self._sent(len(data))
            # half duplex: the modem is busy until its acoustic transmission has ended
            await self.clock.sleep_until(t0 + cfg.tx_latency + len(data) * cfg.byte_time)

    async def _write_paced(self, tr: asyncio.Transport, data: bytes, t0: float) -> bool:
        """Write ``data`` so that byte i goes out once the modem has sent byte
        i - tx_buffer (its acoustic output starting at t0). False if the port went away."""
        bt = self.cfg.byte_time
        ahead = self.cfg.tx_buffer
        n = len(data)
        written = 0
        while written < n:
            if tr.is_closing() or self._transport is not tr:
                self._error(f"{self.cfg.port} lost during a transmission ({written}/{n} bytes)")
                return False
            elapsed = self.clock.now() - t0
            allowed = min(n, ahead + math.floor(elapsed / bt + 1e-9))
            if allowed > written:
                try:
                    tr.write(data[written:allowed])
                except Exception as e:  # the transport reports most errors via lost
                    self._error(f"write to {self.cfg.port} failed: {e}")
                    return False
                written = allowed
            if written < n:
                await self.clock.sleep_until(t0 + (written - ahead + 1) * bt)
        return True
