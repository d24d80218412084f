"""One non-blocking UDP endpoint: the socket under every datagram link of the project.

The surface radio, the GCS telemetry link, the simulated modem, and on the simulator's side
the acoustic link server and the HIL world links all do the same socket work: bind (or
connect) a non-blocking UDP socket, send datagrams without ever blocking or raising, and
read every datagram waiting *now* without waiting for more. :class:`DatagramEndpoint` is that
work, once; what a datagram means stays in each link.

Errors are never raised after :meth:`DatagramEndpoint.open`: a failed send returns False
(the link counts it in its own statistics), and a failed receive (on Linux, mostly the ICMP
"port unreachable" of an earlier send to a peer that is not up yet) is skipped, counted in
:attr:`DatagramEndpoint.receive_errors` and logged at debug level; :data:`MAX_RECV_FAILURES`
of them in a row end one read (the socket is then given back to the event loop).
"""

from __future__ import annotations

import logging
import socket
from collections.abc import Iterator

log = logging.getLogger(__name__)

MAX_DATAGRAM = 65535
"""Largest UDP payload read [bytes]."""
MAX_RECV_FAILURES = 8
"""Receive errors in a row that end one :meth:`DatagramEndpoint.datagrams` read."""

Address = tuple[str, int]


class DatagramEndpoint:
    """A UDP socket bound to ``local`` (``port`` 0: ephemeral), optionally connected to
    ``peer`` (then :meth:`send` sends there and only its datagrams are received).

    ``name`` labels debug log lines (``"radio"``, ``"gcs"``, ...).
    """

    def __init__(
        self,
        local: Address,
        *,
        name: str = "udp",
        peer: Address | None = None,
        broadcast: bool = False,
    ) -> None:
        self.local = (local[0], int(local[1]))
        self.peer = None if peer is None else (peer[0], int(peer[1]))
        self.name = name
        self.broadcast = broadcast
        self.receive_errors = 0
        self.last_error: OSError | None = None  # the latest send or receive error
        self._sock: socket.socket | None = None

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> DatagramEndpoint:
        """Bind (and connect) the socket, non-blocking; returns self. Raises OSError (address
        in use, bad host); a second call does nothing."""
        if self._sock is not None:
            return self
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setblocking(False)
            if self.broadcast:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
            sock.bind(self.local)
            if self.peer is not None:
                sock.connect(self.peer)
        except OSError:
            sock.close()
            raise
        self._sock = sock
        return self

    def close(self) -> None:
        """Close the socket (safe to call twice)."""
        sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()

    @property
    def is_open(self) -> bool:
        return self._sock is not None

    @property
    def local_address(self) -> Address | None:
        """(host, port) actually bound, once open."""
        return None if self._sock is None else self._sock.getsockname()[:2]

    def fileno(self) -> int:
        """The socket's descriptor, e.g. for ``loop.add_reader``. Raises ValueError if closed."""
        if self._sock is None:
            raise ValueError(f"{self.name}: socket not open")
        return self._sock.fileno()

    def socket(self) -> socket.socket:
        """The socket itself, e.g. for ``select``. Raises ValueError if closed."""
        if self._sock is None:
            raise ValueError(f"{self.name}: socket not open")
        return self._sock

    # ------------------------------------------------------------------ sending
    def send_to(self, data: bytes, addr: Address) -> bool:
        """Hand one datagram to the OS for ``addr``; False if closed or the OS refused it
        (buffer full, no route, ICMP from an earlier send). Never raises."""
        sock = self._sock
        if sock is None:
            return False
        try:
            sock.sendto(data, addr)
        except OSError as e:
            self.last_error = e
            log.debug("%s: send to %s:%d failed: %s", self.name, addr[0], addr[1], e)
            return False
        return True

    def send(self, data: bytes) -> bool:
        """Send one datagram to the connected ``peer``; as :meth:`send_to`."""
        sock = self._sock
        if sock is None:
            return False
        try:
            sock.send(data)
        except OSError as e:  # ConnectionRefused: the peer is not up yet
            self.last_error = e
            log.debug("%s: send to %s failed: %s", self.name, self.peer, e)
            return False
        return True

    # ------------------------------------------------------------------ receiving
    def datagrams(self) -> Iterator[tuple[bytes, Address]]:
        """Every datagram waiting in the socket now, as (data, sender), without waiting for
        more. Stops when the socket is empty, closed (also by the caller between two
        datagrams), or after :data:`MAX_RECV_FAILURES` receive errors in a row."""
        failures = 0
        while failures < MAX_RECV_FAILURES:
            sock = self._sock
            if sock is None:
                return
            try:
                data, addr = sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as e:
                failures += 1
                self.receive_errors += 1
                self.last_error = e
                log.debug("%s: receive failed: %s", self.name, e)
                continue
            failures = 0
            yield data, addr[:2]


def resolve(host: str, port: int, what: str = "peer") -> set[Address]:
    """The (IP address, port) pairs ``host:port`` names (IPv4 and IPv6), as ``recvfrom``
    reports a sender. Raises ValueError (naming it as ``what``) for a host that cannot be
    resolved."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
    except OSError as e:
        raise ValueError(f"{what} {host}:{port}: cannot be resolved: {e}") from None
    return {(str(info[4][0]), int(info[4][1])) for info in infos}
