"""The world's end of its link to the orchestrator: lines out on stdout, lines in on stdin.

The lines are :mod:`sitl.multiprocess.protocol`'s. :meth:`OrchestratorLink.say` prints a line
(flushed); :meth:`OrchestratorLink.alive` prints the heartbeat when :data:`ALIVE_PERIOD`
of wall time has passed since the last line, so the orchestrator's watchdog hears from the
world in lockstep, in real time and while the world waits for a vehicle;
:meth:`OrchestratorLink.poll` reads the lines waiting on stdin without blocking;
:meth:`OrchestratorLink.request` prints a fault line and waits for ``ok`` (printing the
heartbeat meanwhile). Without an orchestrator (stdin at its end, as with
``python -m sitl.multiprocess.world_process`` from a shell with ``< /dev/null``) requests
are not waited for.
"""

from __future__ import annotations

import os
import select
import sys
import time
from typing import IO

from sitl.multiprocess import protocol
from sitl.multiprocess.protocol import ACK_TIMEOUT, ALIVE_PERIOD, Line


class OrchestratorLink:
    """Lines to (``out``) and from (file descriptor ``fd_in``) the orchestrator."""

    def __init__(self, out: IO[str] | None = None, fd_in: int | None = None) -> None:
        self._out = out if out is not None else sys.stdout
        self._fd = fd_in if fd_in is not None else sys.stdin.fileno()
        self._buf = b""
        self._eof = False
        self._said = time.monotonic()
        self._inbox: list[Line] = []

    def say(self, text: str) -> None:
        print(text, file=self._out, flush=True)
        self._said = time.monotonic()

    def alive(self, t: float) -> None:
        """The heartbeat at simulated time ``t`` [s], if one is due."""
        if time.monotonic() - self._said >= ALIVE_PERIOD:
            self.say(protocol.alive(t))

    def poll(self) -> list[Line]:
        """Every line from the orchestrator so far (``ok`` lines are kept for
        :meth:`request`), without blocking."""
        self._read(0.0)
        out = [m for m in self._inbox if m.word != protocol.OK]
        self._inbox = [m for m in self._inbox if m.word == protocol.OK]
        return out

    def request(self, text: str, t: float) -> bool:
        """Print ``text`` and wait for ``ok`` (at most :data:`ACK_TIMEOUT` s of wall time,
        heartbeats meanwhile, ``t`` [s] their simulated time); True when it came (or
        there is no orchestrator to ask)."""
        self._inbox = [m for m in self._inbox if m.word != protocol.OK]
        self.say(text)
        deadline = time.monotonic() + ACK_TIMEOUT
        while not self._eof:
            for i, m in enumerate(self._inbox):
                if m.word == protocol.OK:
                    del self._inbox[i]
                    return True
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self._read(min(ALIVE_PERIOD, remaining))
            self.alive(t)
        return True

    def _read(self, timeout: float) -> None:
        if self._eof:
            return
        try:
            ready, _, _ = select.select([self._fd], [], [], timeout)
            if not ready:
                return
            data = os.read(self._fd, 4096)
        except (OSError, ValueError):
            data = b""
        if not data:
            self._eof = True
            return
        self._buf += data
        *lines, self._buf = self._buf.split(b"\n")
        for raw in lines:
            m = protocol.parse(raw.decode(errors="replace"))
            if m is not None:
                self._inbox.append(m)
