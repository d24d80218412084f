"""The emulated modem's own clock: microseconds since its boot, with an offset and a drift.

World time ``t`` [s] (the SITL's simulated time, or the wall clock of the real-time shell)
maps to the modem's clock as ``T(t) = offset + (t - t_boot) (1 + drift_ppm 1e-6)`` [s],
read by the host in whole microseconds (:meth:`ModemClock.us`). ``offset`` is the clock's
reading at ``t_boot``: the mission's offset at the start of a run, 0 after an emulated
reboot (a real S2C counts from its power-up). Pure arithmetic, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class ModemClock:
    """The clock of one modem (see the module docstring); ``drift_ppm`` in parts per
    million (+ = the modem's clock runs fast)."""

    offset: float = 0.0  # [s] reading at t_boot
    drift_ppm: float = 0.0
    t_boot: float = 0.0  # [s, world] when this reading was ``offset``

    @property
    def rate(self) -> float:
        """Modem seconds per world second."""
        return 1.0 + self.drift_ppm * 1e-6

    def modem(self, t: float) -> float:
        """The modem's clock [s] at world time ``t`` [s]."""
        return self.offset + (t - self.t_boot) * self.rate

    def us(self, t: float) -> int:
        """The modem's clock at world time ``t``, in whole microseconds (floor: what its
        counter shows at that instant; 1 ns of slack for the float round trip of
        :meth:`world_of_us`)."""
        return math.floor(self.modem(t) * 1e6 + 1e-3)

    def world(self, modem_s: float) -> float:
        """The world time [s] at which the modem's clock reads ``modem_s`` [s]."""
        return self.t_boot + (modem_s - self.offset) / self.rate

    def world_of_us(self, us: int) -> float:
        """The world time [s] at which the modem's counter reaches ``us`` microseconds."""
        return self.world(us * 1e-6)

    def reboot(self, t: float) -> None:
        """The modem restarts at world time ``t``: its clock reads 0 there."""
        self.offset, self.t_boot = 0.0, t
