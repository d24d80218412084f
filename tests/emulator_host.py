"""A TCP host of an emulated S2C modem for the emulator's tests: commands out (through the
one AT grammar), answers and notifications in (the driver's framer)."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable

from medusa_onboard.links.modem.evologics import at


class AtHost:
    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=2.0)
        self.framer = at.OutputFramer()
        self.framer.expect_value = True

    def send(self, cmd: at.CommandItem | bytes) -> None:
        self.sock.sendall(cmd if isinstance(cmd, bytes) else at.format_command(cmd))

    def _recv(self, timeout: float) -> list:
        self.sock.settimeout(timeout)
        data = self.sock.recv(65536)
        if not data:
            raise ConnectionResetError("closed by the modem")
        return self.framer.feed(data)

    def read(self, wait: float = 0.2) -> list:
        """Everything the modem wrote within ``wait`` [s, wall]; [] if nothing."""
        got: list = []
        try:
            got += self._recv(wait) if wait > 0 else []
            while True:
                got += self._recv(0.05)
        except (TimeoutError, BlockingIOError):
            pass
        return got

    def until(self, pred: Callable[[list], bool], timeout: float = 5.0) -> list:
        """Items read until ``pred(items)`` holds (fails after ``timeout`` [s, wall])."""
        got: list = []
        deadline = time.monotonic() + timeout
        while not pred(got):
            left = deadline - time.monotonic()
            assert left > 0, f"timed out with {got}"
            got += self._recv(left)
        return got
