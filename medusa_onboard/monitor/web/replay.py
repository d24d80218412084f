"""A recorded ``.tlog`` played with a time slider: play, pause, seek, speed (no network).

:class:`ReplayPlayer` holds every frame of the file as bytes with its record time
(:func:`medusa_onboard.links.tlog.read_tlog`; decoded when played, so a long log costs its
size in memory, not that of decoded messages) and a play head ``t`` [s, Unix, the log's
stamps] between :attr:`t0` and :attr:`t_end`. :meth:`advance` moves the head on by
the wall time since the last call times :attr:`speed` while playing and returns the
messages it passed; :meth:`seek` puts the head anywhere: forward it returns the messages
passed, backward it starts over (``restart`` True: the caller rebuilds its picture from
the messages returned, those from the start of the log to the new head); :meth:`resume_from`
puts the head back at a record the caller has a picture of (a checkpoint,
:mod:`~medusa_onboard.monitor.web.checkpoints`), so that a seek from there returns only
the messages after it. :attr:`applied` is the index of the first record not returned.
"""

from __future__ import annotations

import bisect
import time
from collections.abc import Callable
from pathlib import Path

from medusa_onboard.monitor.sources import Message, ReplaySource


class ReplayPlayer(ReplaySource):
    """See the module docstring (the file read by :class:`~medusa_onboard.monitor.sources.
    ReplaySource`: OSError when it cannot be read, ValueError when it holds no MAVLink frame
    or ``speed`` is not > 0)."""

    def __init__(self, path: Path, speed: float = 1.0, *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(path, speed, clock=clock)
        self._times = [t_us * 1e-6 for t_us, _ in self.records]  # [s]
        self.t = self.t0
        self.playing = True
        self._wall = clock()
        self._i = 0  # the first record not yet returned

    @property
    def description(self) -> str:
        return f"replay {self.path.name}"

    def now(self) -> float:
        return self.t

    def _take(self, t: float) -> list[tuple[float, Message]]:
        j = bisect.bisect_right(self._times, t, lo=self._i)
        out = []
        for k in range(self._i, j):
            try:
                out.append((self._times[k], self._mav.decode(bytearray(self.records[k][1]))))
            except Exception:  # read_tlog checked it; defensive
                self.malformed += 1
        self._i = j
        return out

    def advance(self) -> list[tuple[float, Message]]:
        """The messages the head passed since the last call (none while paused)."""
        wall = self._clock()
        dt, self._wall = wall - self._wall, wall
        if self.playing:
            self.t = min(self.t_end, self.t + dt * self.speed)
            if self.t >= self.t_end:
                self.playing = False
        return self._take(self.t)

    def seek(self, t: float) -> tuple[bool, list[tuple[float, Message]]]:
        """Put the head at ``t`` (clamped to the log); (restart, the messages to apply)."""
        t = min(max(t, self.t0), self.t_end)
        restart = t < self.t
        if restart:
            self._i = 0
        self.t = t
        self._wall = self._clock()
        return restart, self._take(t)

    @property
    def applied(self) -> int:
        return self._i

    def resume_from(self, index: int, t: float) -> None:
        """The head at ``t`` [s] with the records before ``index`` applied by the caller
        (its picture restored to there)."""
        if not 0 <= index <= len(self.records):
            raise ValueError(f"record index {index} outside the log (0..{len(self.records)})")
        self._i, self.t = index, t

    def state(self) -> dict[str, float | bool]:
        return {"t0": self.t0, "t_end": self.t_end, "t": self.t, "playing": self.playing,
                "speed": self.speed}
