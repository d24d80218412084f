"""Checkpoints of a replay's picture, so that a seek plays minutes of log, not hours
(no I/O).

While a log is played (or sought through), :meth:`Checkpoints.offer` keeps a deep copy of
the :class:`~medusa_onboard.monitor.fleet.FleetModel` and the
:class:`~medusa_onboard.monitor.web.tracks.Tracks` once per :data:`EVERY` s of log (the
first time the head passes each multiple of it after the log's start), with the index of
the first record not yet applied. A seek to ``t`` restores the latest checkpoint at or
before ``t`` (:meth:`Checkpoints.before`: a copy again, the checkpoint stays as taken) and
plays the log from there: at most :data:`EVERY` s of log, instead of the whole log from its
start when seeking back. Taken as the head gets there rather than in a pass at load: the
log opens as fast as before, and a seek forward past the head plays from the head, as
before, once.

Memory: a checkpoint holds the model (bounded: the latest values, a bounded log, the
receive stamps of the rate window only: those older are dropped first, as the next view
would) and the
thinned tracks (at most :attr:`~medusa_onboard.monitor.web.tracks.Thinning.max_points` per
vehicle), so :data:`EVERY` = 300 s keeps 12 per hour of log (benchmarks/web_seek.py).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

from medusa_onboard.monitor.fleet import FleetModel
from medusa_onboard.monitor.web.tracks import Tracks

EVERY = 300.0
"""[s of log] between two checkpoints."""


@dataclass(frozen=True)
class Checkpoint:
    """The picture with the log applied up to record ``index`` (excluded), head at ``t``
    [s, the log's stamps]."""

    t: float
    index: int
    model: FleetModel
    tracks: Tracks

    def restore(self) -> tuple[FleetModel, Tracks]:
        """Copies of the model and the tracks (the checkpoint is left as taken)."""
        return copy.deepcopy(self.model), copy.deepcopy(self.tracks)


class Checkpoints:
    """One log's checkpoints from its start ``t0`` [s], every ``every`` s of log."""

    def __init__(self, t0: float, every: float = EVERY) -> None:
        if not every > 0 or not math.isfinite(every):
            raise ValueError(f"checkpoint interval must be > 0 s, got {every!r}")
        self.t0 = t0
        self.every = every
        self._by_slot: dict[int, Checkpoint] = {}

    def __len__(self) -> int:
        return len(self._by_slot)

    def offer(self, t: float, index: int, model: FleetModel, tracks: Tracks) -> bool:
        """Keep a copy of the picture at head ``t`` (records before ``index`` applied) if
        none is kept yet for the interval ``t`` is in (none in the first); True if kept."""
        slot = self._slot(t)
        if slot < 1 or slot in self._by_slot:
            return False
        for v in model.vehicles.values():  # drop the receive stamps older than the rate
            v.rate(t, model.thresholds.rate_window)  # window (any later view would): bounded
        self._by_slot[slot] = Checkpoint(t, index, copy.deepcopy(model), copy.deepcopy(tracks))
        return True

    def _slot(self, t: float) -> int:
        return math.floor((t - self.t0) / self.every + 1e-9)  # a boundary is its own slot

    def boundaries(self, a: float, b: float) -> list[float]:
        """The multiples of the interval after the start in (``a``, ``b``] [s] that have
        no checkpoint yet: where a play from ``a`` to ``b`` stops to take one."""
        return [self.t0 + k * self.every for k in range(max(1, self._slot(a) + 1),
                                                          self._slot(b) + 1)
                if k not in self._by_slot]

    def before(self, t: float) -> Checkpoint | None:
        """The latest checkpoint at or before ``t``, None if there is none."""
        best = None
        for cp in self._by_slot.values():
            if cp.t <= t and (best is None or cp.t > best.t):
                best = cp
        return best
