"""The follower's simulated pressure-depth sensor (the world's view of ``NavSample.depth``).

A reading is the true depth [m, positive down] plus a fixed offset (``[sensors]
depth_offset``) plus Gaussian noise (``depth_sigma``), taken at ``depth_rate`` Hz on the
grid t = k / depth_rate and held between readings (a slower sensor than the control
loop repeats its last value). The noise comes from its own seeded stream, one draw per
reading whether or not a fault uses it, so the other sensors' noise and this one's
sequence never depend on faults. Faults (:mod:`sitl.faults`): ``depth_lost`` gives None,
``depth_stuck`` holds the reading it had when the fault began, ``depth_offset`` adds its
value to new readings.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from sitl.faults import Faults
from sitl.mission import Sensors


class DepthSensor:
    """Sample-and-hold pressure depth of one vehicle; :meth:`read` once per sensor tick."""

    def __init__(self, sensors: Sensors, faults: Faults, noise: Callable[[], float]) -> None:
        self._sigma = sensors.depth_sigma
        self._offset = sensors.depth_offset
        self._rate = sensors.depth_rate
        self._faults = faults
        self._noise = noise
        self._k = -1  # index of the last reading on the t = k / depth_rate grid
        self._held: float | None = None

    def read(self, t: float, z: float) -> float | None:
        """The reading [m] at mission time ``t`` [s] of a vehicle at true depth ``z`` [m]."""
        k = math.floor(t * self._rate + 1e-9)
        if k != self._k:
            self._k = k
            n = self._noise()
            if not self._faults.depth_stuck(t):
                self._held = (z + self._offset + self._faults.depth_offset(t)
                              + self._sigma * n)
        if self._faults.depth_lost(t):
            return None
        return self._held
