"""N emulated S2C modems on the wall clock: ``medusa-sitl emulate``, for a lab and a benchmark.

    medusa-sitl emulate MISSION.toml --at N,E,D --at N,E,D [...] [--port 9200]
        [--host-latency-ms X] [--seed S] [--data-mode] [--pty-dir DIR] [--duration S]

Modem ``k`` (address ``k``, from 1) sits at the ``k``-th ``--at`` position (NED [m],
fixed) and serves AT commands on TCP ``127.0.0.1:(port + k - 1)`` (9200, 9201, ...; and on
``DIR/modem<k>`` as a pty with ``--pty-dir``). The modems share the mission's acoustic
channel (:class:`~sitl.physics.channel.AcousticChannel`: airtime, propagation, noise,
losses, multipath as the mission's ``[channel]`` says) and have the mission's clocks
(``[sitl.evologics]``). World time is wall seconds since the start. With
``--host-latency-ms X`` every line to a host is held back a further U(0, X) ms (order
kept, as on a TCP link), the host-side latency that ranging on the modems' clocks is
immune to and host-time ranging is not. The loop wakes when something is due (a
delivery, a modem's event, a held line, a host's bytes), at least every :data:`STEP` s.
Prints ``ready <port> ...`` once every port listens; stops on SIGINT / SIGTERM or after
``--duration``.
"""

from __future__ import annotations

import heapq
import math
import select
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from medusa_onboard.links.modem.evologics import at
from sitl.emulator.fleet import ModemFleet
from sitl.emulator.host import GUARD_TIME, HostPort
from sitl.emulator.setup import modem_for
from sitl.mission import Mission
from sitl.physics.channel import AcousticChannel

STEP = 0.005  # [s, wall] the loop's longest sleep


class Stop(Exception):
    """SIGTERM / SIGINT."""


def _stop(signum: int, frame: object) -> None:
    raise Stop


class RealtimeEmulator:
    """The modems, their ports and the channel of one ``medusa-sitl emulate``."""

    def __init__(self, m: Mission, positions: Sequence[tuple[float, float, float]],
                 port: int, latency: float = 0.0, seed: int = 1, data_mode: bool = False,
                 pty_dir: Path | None = None) -> None:
        if len(positions) < 2:
            raise ValueError("the emulator needs at least two modems (two --at)")
        ids = list(range(1, len(positions) + 1))
        self.channel = AcousticChannel(m.channel, ids, seed=seed)
        modems = {i: modem_for(m, i, data_mode=data_mode) for i in ids}
        self.fleet = ModemFleet(self.channel, modems, dict(zip(ids, positions, strict=True)))
        self.hosts = {i: HostPort(port + i - 1 if port else 0,
                                  None if pty_dir is None else pty_dir / f"modem{i}")
                      for i in ids}
        self.latency = latency
        self._rng = np.random.default_rng(seed)
        self._held: list[tuple[float, int, int, bytes]] = []  # (due, n, modem, bytes)
        self._last_due = dict.fromkeys(ids, -math.inf)
        self._n = 0
        self._generation = {i: 0 for i in ids}
        self.t0 = time.monotonic()

    @property
    def ports(self) -> list[int]:
        return [h.port for h in self.hosts.values()]

    def now(self) -> float:
        return time.monotonic() - self.t0

    def run(self, duration: float = math.inf) -> None:
        """Serve until ``duration`` [s, wall] passed (or a signal)."""
        while self.now() < duration:
            fds = [fd for h in self.hosts.values() for fd in h.readers()]
            wfds = [fd for h in self.hosts.values() for fd in h.writers()]
            select.select(fds, wfds, [], self._timeout())
            self.step(self.now())

    def _timeout(self) -> float:
        """Until the next thing due (a held line, a delivery, a modem's event), at most
        :data:`STEP`."""
        nxt = [self._held[0][0]] if self._held else []
        due = self.fleet.next_due()
        if due is not None:
            nxt.append(due)
        return max(0.0, min([STEP, *(x - self.now() for x in nxt)]))

    def step(self, t: float) -> None:
        """Commands in, the fleet's step, lines out (after their host latency)."""
        modems = self.fleet.modems
        for i, h in self.hosts.items():
            h.feed(t, modems[i], GUARD_TIME)
        for i, items in self.fleet.step(t, STEP).items():
            m, h = modems[i], self.hosts[i]
            data = [at.format_output(x, data_mode=m.data_mode) for x in items]
            for line in data:
                self._hold(t, i, line)
            if m.generation != self._generation[i]:  # rebooted: drop the host until up
                self._generation[i] = m.generation
                self._flush(math.inf, only=i)
                h.close_listener()
            if not m.booting(t):
                h.listen()
        self._flush(t)
        for h in self.hosts.values():
            h.flush()

    def _hold(self, t: float, i: int, line: bytes) -> None:
        due = t + (self._rng.uniform(0.0, self.latency) if self.latency > 0 else 0.0)
        due = max(due, self._last_due[i])  # a line never overtakes the one before
        self._last_due[i] = due
        self._n += 1
        heapq.heappush(self._held, (due, self._n, i, line))

    def _flush(self, t: float, only: int | None = None) -> None:
        keep = []
        while self._held and self._held[0][0] <= t:
            due, n, i, line = heapq.heappop(self._held)
            if only is not None and i != only:
                keep.append((due, n, i, line))
                continue
            self.hosts[i].write_bytes(line)
        for item in keep:
            heapq.heappush(self._held, item)

    def close(self) -> None:
        for h in self.hosts.values():
            h.close()


def serve(m: Mission, positions: Sequence[tuple[float, float, float]], port: int,
          latency_ms: float, seed: int, data_mode: bool, pty_dir: Path | None,
          duration: float) -> int:
    """``medusa-sitl emulate``: build, say ``ready``, serve, stop on a signal. Exit 0."""
    emu = RealtimeEmulator(m, positions, port, latency_ms / 1e3, seed, data_mode, pty_dir)
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    print("ready " + " ".join(str(p) for p in emu.ports), flush=True)
    try:
        emu.run(duration)
    except Stop:
        pass
    finally:
        emu.close()
        for i, mod in emu.fleet.modems.items():
            print(f"modem {i}: {vars(mod.stats)}", file=sys.stderr)
    return 0
