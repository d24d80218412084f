"""The byte pipes to an EvoLogics modem: its Ethernet port (TCP) or its serial line.

Both hand every chunk read to ``on_data(bytes)`` and report the end of the connection
once, to ``on_lost(exc)``. TCP is a non-blocking socket read by the event loop
(``add_reader``) and, in lockstep SITL, by :meth:`TcpTransport.read_now` (what is in the
socket now, without waiting: the daemon's ``drain``). The serial line is
pyserial-asyncio-fast, read by the event loop only.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
from abc import ABC, abstractmethod
from collections.abc import Callable

import serial_asyncio_fast

from medusa_onboard.links.modem.configs import EvologicsModemConfig

OnData = Callable[[bytes], None]
OnLost = Callable[[Exception | None], None]
_READ = 65536


class Transport(ABC):
    def __init__(self, on_data: OnData, on_lost: OnLost) -> None:
        self.on_data = on_data
        self.on_lost = on_lost
        self._lost = False

    @abstractmethod
    async def open(self) -> None:
        """Connect; raises OSError (or a serial error) when it cannot."""

    @abstractmethod
    def write(self, data: bytes) -> None:
        """Queue bytes for the modem (never blocks)."""

    @abstractmethod
    def close(self) -> None:
        """Close (idempotent); does not call ``on_lost``."""

    def read_now(self) -> int:
        """Read what is waiting without blocking; returns the number of reads."""
        return 0

    def fail(self, exc: Exception) -> None:
        """Give the connection up (the modem stopped answering): closed, ``on_lost``."""
        self._gone(exc)

    def _gone(self, exc: Exception | None) -> None:
        if not self._lost:
            self._lost = True
            self.close()
            self.on_lost(exc)


class TcpTransport(Transport):
    """The modem's Ethernet port: one TCP connection, non-blocking."""

    def __init__(self, host: str, port: int, timeout: float, on_data: OnData,
                 on_lost: OnLost) -> None:
        super().__init__(on_data, on_lost)
        self.addr = (host, port)
        self.timeout = timeout
        self._sock: socket.socket | None = None
        self._out = bytearray()

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        infos = await loop.getaddrinfo(*self.addr, type=socket.SOCK_STREAM)
        family, kind, proto, _, addr = infos[0]
        sock = socket.socket(family, kind, proto)
        sock.setblocking(False)
        try:
            await asyncio.wait_for(loop.sock_connect(sock, addr), self.timeout)
        except TimeoutError:
            sock.close()
            raise OSError(f"connect to {self.addr[0]}:{self.addr[1]} timed out after "
                          f"{self.timeout:g} s") from None
        except BaseException:
            sock.close()
            raise
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock = sock
        loop.add_reader(sock.fileno(), self.read_now)

    def read_now(self) -> int:
        sock, reads = self._sock, 0
        while sock is not None and sock is self._sock:
            try:
                data = sock.recv(_READ)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as e:
                self._gone(e)
                break
            reads += 1
            if not data:
                self._gone(None)
                break
            self.on_data(data)
        return reads

    def write(self, data: bytes) -> None:
        if self._sock is None:
            return
        self._out += data
        self._flush()

    def _flush(self) -> None:
        sock = self._sock
        if sock is None:
            return
        try:
            n = sock.send(self._out)
        except (BlockingIOError, InterruptedError):
            n = 0
        except OSError as e:
            self._gone(e)
            return
        del self._out[:n]
        loop = asyncio.get_running_loop()
        if self._out:
            loop.add_writer(sock.fileno(), self._flush)
        else:
            loop.remove_writer(sock.fileno())

    def close(self) -> None:
        sock, self._sock = self._sock, None
        self._out.clear()
        if sock is None:
            return
        with contextlib.suppress(Exception):
            loop = asyncio.get_running_loop()
            loop.remove_reader(sock.fileno())
            loop.remove_writer(sock.fileno())
        sock.close()


class _SerialProtocol(asyncio.Protocol):
    def __init__(self, owner: SerialTransport) -> None:
        self.owner = owner

    def data_received(self, data: bytes) -> None:
        self.owner.on_data(data)

    def connection_lost(self, exc: Exception | None) -> None:
        self.owner._gone(exc)


class SerialTransport(Transport):
    """The modem's RS-232 line (pyserial-asyncio-fast)."""

    def __init__(self, port: str, baudrate: int, on_data: OnData, on_lost: OnLost) -> None:
        super().__init__(on_data, on_lost)
        self.port = port
        self.baudrate = baudrate
        self._tr: asyncio.Transport | None = None

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        tr, _ = await serial_asyncio_fast.create_serial_connection(
            loop, lambda: _SerialProtocol(self), self.port, baudrate=self.baudrate)
        self._tr = tr

    def write(self, data: bytes) -> None:
        if self._tr is not None and not self._tr.is_closing():
            self._tr.write(data)

    def close(self) -> None:
        tr, self._tr = self._tr, None
        if tr is not None:
            self._lost = True  # our own close: connection_lost must not report a loss
            tr.close()


def make_transport(cfg: EvologicsModemConfig, on_data: OnData, on_lost: OnLost) -> Transport:
    """The transport ``cfg.transport`` names."""
    if cfg.transport == "tcp":
        return TcpTransport(cfg.host, cfg.port, cfg.connect_timeout, on_data, on_lost)
    return SerialTransport(cfg.serial_port, cfg.baudrate, on_data, on_lost)
