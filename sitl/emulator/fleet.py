"""Several emulated modems over one :class:`~sitl.physics.channel.AcousticChannel`, pure.

The core of the real-time shell (:mod:`sitl.emulator.realtime`), and of the tests: no
I/O, no clock of its own. Each :meth:`ModemFleet.step` at time ``t`` [s] hands every
delivery due by ``t`` to its modem, takes every modem's output due by ``t`` and puts on the
channel every transmission that starts before ``t + horizon`` (positions of the
transducers fixed, NED [m], as given).
"""

from __future__ import annotations

from collections.abc import Mapping

from medusa_onboard.links.modem.evologics import at_items as it
from sitl.emulator import air
from sitl.emulator.modem import S2CModem
from sitl.physics.channel import AcousticChannel


class ModemFleet:
    """Modems by node id (the channel's nodes) at fixed ``positions``."""

    def __init__(self, channel: AcousticChannel, modems: Mapping[int, S2CModem],
                 positions: Mapping[int, tuple[float, float, float]]) -> None:
        missing = set(channel.nodes) - set(modems)
        if missing:
            raise ValueError(f"no modem for channel node(s) {sorted(missing)}")
        self.channel = channel
        self.modems = dict(modems)
        self.positions = dict(positions)
        self.rejected = 0  # transmissions the channel refused (handed over too late)

    def step(self, t: float, horizon: float) -> dict[int, list[it.OutputItem]]:
        """One step at ``t`` [s] (see the module docstring); each modem's output."""
        for d in self.channel.poll(t):
            self.modems[d.dst].heard(t, d.t_rx_start, d.frame)
        out = {i: m.output(t) for i, m in self.modems.items()}
        for i, m in self.modems.items():
            for start, frame in m.transmissions(t + horizon):
                try:
                    self.channel.transmit(start, i, frame, self.positions,
                                          header=air.HEADER.size)
                except ValueError:
                    self.rejected += 1
        return out

    def next_due(self) -> float | None:
        """The earliest time [s] something happens (a delivery, a modem's event)."""
        times = [m.next_due() for m in self.modems.values()]
        times.append(self.channel.next_event_time())
        known = [x for x in times if x is not None]
        return min(known) if known else None
