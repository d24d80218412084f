"""The emulated modem's host port: an AT server on TCP (127.0.0.1) or a pty, non-blocking.

The S2C's Ethernet interface is a TCP server (port 9200 on a real modem); this one takes
one host at a time (a new connection replaces the one before: a lab host that restarts is
let in at once) and listens on 127.0.0.1 only. With ``pty``, the modem is also a serial
device: a pseudo-terminal whose slave end is linked at the given path (the host opens it
like ``/dev/ttyUSB1``). Bytes in are framed into commands by the one AT grammar
(``medusa_onboard.links.modem.evologics.at``); items out are formatted by it, wrapped for
data mode when the modem is in it. Writes never block: what the host does not read is
buffered up to :data:`MAX_BUFFER` bytes, then dropped and counted. No clock, no modem:
:class:`HostPort` only moves bytes; the shells call it from their select loop.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import socket
import tty
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from medusa_onboard.links.modem.evologics import at
from medusa_onboard.links.modem.evologics import at_items as it

GUARD_TIME = 1.0  # [s] the S2C's default guard time around a bare +++
MAX_BUFFER = 1 << 20  # [bytes] unread output kept for a slow host
READ_SIZE = 65536
_LINE = re.compile(rb"[^\r\n]*(?:\r\n|\r|\n)|[^\r\n]+")  # pieces, each to its line end


class Modem(Protocol):
    """What the port hands commands to (:class:`sitl.emulator.modem.S2CModem`)."""

    data_mode: bool

    def command(self, t: float, cmd: it.CommandItem | str) -> None: ...


@dataclass
class HostStats:
    connections: int = 0
    bytes_in: int = 0
    bytes_out: int = 0
    dropped_out: int = 0  # bytes the host did not read in time
    bad_lines: int = 0  # lines the grammar could not parse (answered ERROR WRONG FORMAT)


class HostPort:
    """One modem's host side: a TCP listener on ``127.0.0.1:port`` (0: ephemeral, see
    :attr:`port`) and/or a pty linked at ``pty_link``."""

    def __init__(self, port: int | None, pty_link: str | Path | None = None) -> None:
        if port is None and pty_link is None:
            raise ValueError("a host port needs a TCP port or a pty")
        self.want_port = port
        self.stats = HostStats()
        self._listener: socket.socket | None = None
        self._client: socket.socket | None = None
        self._pty: tuple[int, int] | None = None  # (master, slave)
        self._pty_link = None if pty_link is None else Path(pty_link)
        self._out = bytearray()
        self._framer = at.InputFramer()
        self._last_in = -math.inf  # [s] the shell's time of the last byte in
        self.port = 0
        self.listen()
        if self._pty_link is not None:
            self._open_pty()

    # ------------------------------------------------------------------ lifecycle
    def listen(self) -> None:
        """Open the TCP listener (again, after :meth:`close_listener`)."""
        if self.want_port is None or self._listener is not None:
            return
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", self.port or self.want_port))
        s.listen(4)
        s.setblocking(False)
        self._listener = s
        self.port = s.getsockname()[1]

    def close_listener(self) -> None:
        """Stop taking connections and drop the host (a rebooting modem)."""
        self.drop()
        if self._listener is not None:
            self._listener.close()
            self._listener = None

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._pty = (master, slave)
        link = self._pty_link
        assert link is not None
        with contextlib.suppress(FileNotFoundError):
            link.unlink()
        link.symlink_to(os.ttyname(slave))

    def close(self) -> None:
        self.close_listener()
        if self._pty is not None:
            for fd in self._pty:
                with contextlib.suppress(OSError):
                    os.close(fd)
            self._pty = None
            if self._pty_link is not None:
                with contextlib.suppress(OSError):
                    self._pty_link.unlink()

    def drop(self) -> None:
        """Close the host's TCP connection (the pty stays: a serial line has no
        connection) and forget what it had half-written and not read."""
        if self._client is not None:
            self._client.close()
            self._client = None
        self._out.clear()
        self._framer.clear()

    @property
    def connected(self) -> bool:
        return self._client is not None or self._pty is not None

    # ------------------------------------------------------------------ select
    def readers(self) -> list[int]:
        """File descriptors to watch for reading (listener, client, pty)."""
        fds = [s.fileno() for s in (self._listener, self._client) if s is not None]
        return fds + ([self._pty[0]] if self._pty is not None else [])

    def listener(self) -> list[int]:
        """The listener's file descriptor while it listens (new connections)."""
        return [] if self._listener is None else [self._listener.fileno()]

    def writers(self) -> list[int]:
        if not self._out:
            return []
        if self._client is not None:
            return [self._client.fileno()]
        return [self._pty[0]] if self._pty is not None else []

    def accept(self) -> bool:
        """Take a waiting connection (replacing the current host); True if one came."""
        if self._listener is None:
            return False
        try:
            conn, _ = self._listener.accept()
        except (BlockingIOError, InterruptedError):
            return False
        self.drop()
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._client = conn
        self.stats.connections += 1
        return True

    # ------------------------------------------------------------------ bytes
    def feed(self, t: float, modem: Modem, guard: float) -> None:
        """Hand ``modem`` every command the host has written so far (new connections taken
        first), at time ``t`` [s]: framed line by line in the mode the modem is in after
        the line before (an ``ATC`` changes how the next line reads); a line the grammar
        drops reaches the modem as its reason. A bare ``+++`` held for ``guard`` [s] of
        silence is the guard-time escape."""
        self.accept()
        data = self._read()
        fr = self._framer
        if data:
            self.stats.bytes_in += len(data)
            self._last_in = t
            for piece in _LINE.findall(data):
                self._commands(t, modem, piece)
        elif fr.pending() and t - self._last_in >= guard:
            fr.mode = "data" if modem.data_mode else "command"
            for cmd in fr.guard_elapsed():
                modem.command(t, cmd)

    def _commands(self, t: float, modem: Modem, piece: bytes) -> None:
        fr = self._framer
        fr.mode = "data" if modem.data_mode else "command"
        dropped = sum(fr.dropped.values())
        for cmd in fr.feed(piece):
            modem.command(t, cmd)
        bad = sum(fr.dropped.values()) - dropped
        self.stats.bad_lines += bad
        for _ in range(bad):  # answered ERROR, as the modem does
            modem.command(t, "dropped by the grammar")

    def _read(self) -> bytes:
        chunks = []
        while self._client is not None:
            try:
                chunk = self._client.recv(READ_SIZE)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                chunk = b""
            if not chunk:  # the host closed
                self.drop()
                break
            chunks.append(chunk)
        while self._pty is not None:
            try:
                chunk = os.read(self._pty[0], READ_SIZE)
            except (BlockingIOError, InterruptedError, OSError):
                break
            if not chunk:
                break
            chunks.append(chunk)
        return b"".join(chunks)

    def write(self, items: list[it.OutputItem], data_mode: bool) -> None:
        """Send ``items`` to the host (formatted, wrapped for data mode); without a host
        they are lost (a modem with nobody connected prints to nobody)."""
        self.write_bytes(b"".join(at.format_output(i, data_mode=data_mode) for i in items))

    def write_bytes(self, data: bytes) -> None:
        """Send bytes already formatted (lost without a host)."""
        if not data or not self.connected:
            return
        self._out += data
        self.flush()

    def flush(self) -> None:
        """Write what the host can take now; beyond :data:`MAX_BUFFER` unread, drop."""
        while self._out:
            try:
                if self._client is not None:
                    n = self._client.send(self._out)
                elif self._pty is not None:
                    n = os.write(self._pty[0], self._out)
                else:
                    break
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.drop()
                break
            self.stats.bytes_out += n
            del self._out[:n]
        if len(self._out) > MAX_BUFFER:
            self.stats.dropped_out += len(self._out)
            self._out.clear()
