"""A state file rewritten from a thread, so that the caller does not wait for the disk.

:class:`BackgroundWriter` keeps the newest text it was given for one file and writes it with
:func:`~medusa_onboard.links.state_file.write_atomic` (temporary file, fsync, rename) from a
daemon thread; texts given while a write is running coalesce into the newest one. What a
reader or the next start sees is, as before, the old file or a new one, never a torn one:
only *when* the newest state reaches the disk changes (one write's time later, some
milliseconds: a crash in that window forgets what was given during it).
:meth:`BackgroundWriter.flush` waits until everything given is written, :meth:`close` also
ends the thread.

Why: the leaders' radio receivers save their replay-protection state after every accepted
frame (docs/security.md), and an fsync on the
vehicle computer's disk takes milliseconds (4 ms measured on the SITL machine's ext4) in
the middle of the control frame.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from pathlib import Path

from medusa_onboard.links.state_file import write_atomic


class BackgroundWriter:
    """Writes the newest text given to ``path`` from a thread; ``on_error`` is called (from
    that thread) for each write that failed with OSError (the text is then dropped: the next
    one given is written)."""

    def __init__(self, path: Path, on_error: Callable[[OSError], None] | None = None) -> None:
        self.path = Path(path)
        self._on_error = on_error
        self._cv = threading.Condition()
        self._pending: str | None = None
        self._busy = False
        self._closed = False
        self._thread: threading.Thread | None = None

    def submit(self, text: str) -> None:
        """Have ``text`` written (replacing any text given before and not yet written)."""
        with self._cv:
            if self._closed:
                raise ValueError(f"{self.path}: writer closed")
            self._pending = text
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, daemon=True,
                                                name=f"state-writer {self.path.name}")
                self._thread.start()
            self._cv.notify_all()

    def flush(self, timeout: float | None = None) -> bool:
        """Wait until every text given is written (or failed); False on ``timeout`` [s]."""
        with self._cv:
            return self._cv.wait_for(lambda: self._pending is None and not self._busy,
                                     timeout)

    def close(self, timeout: float | None = None) -> bool:
        """:meth:`flush`, then end the thread; False if the last write did not finish
        within ``timeout`` [s]."""
        done = self.flush(timeout)
        with self._cv:
            self._closed = True
            self._cv.notify_all()
        if self._thread is not None and done:
            self._thread.join(timeout)
        return done

    def _run(self) -> None:
        # SIGINT / SIGTERM go to the main thread only: delivered here while the daemon
        # swaps its handlers (SIG_DFL for an instant) they would kill the process
        signal.pthread_sigmask(signal.SIG_BLOCK, (signal.SIGINT, signal.SIGTERM))
        while True:
            with self._cv:
                self._cv.wait_for(lambda: self._pending is not None or self._closed)
                if self._pending is None:  # closed, nothing left
                    return
                text, self._pending, self._busy = self._pending, None, True
            try:
                write_atomic(self.path, text)
            except OSError as e:
                if self._on_error is not None:
                    self._on_error(e)
            finally:
                with self._cv:
                    self._busy = False
                    self._cv.notify_all()
