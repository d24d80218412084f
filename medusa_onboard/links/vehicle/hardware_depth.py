"""The depth part of the hardware link (:mod:`medusa_onboard.links.vehicle.hardware`).

Read: the pressure-depth sensor's absolute pressure ``press_abs`` [hPa] of
``SCALED_PRESSURE2`` (``pressure_source = "scaled_pressure2"``, the default: ArduSub's
convention for the external depth sensor, the Bar30) or of ``SCALED_PRESSURE``
(``"scaled_pressure"``), converted by :func:`~.pressure.pressure_to_depth` with the
config's ``surface_pressure`` [hPa] (the standard atmosphere, or what the vehicle read at
the surface on the day). ``"none"``: a vehicle without a depth sensor (the leaders). A
pressure that is not finite or not positive is counted (``bad_pressure``) and dropped.
Each NavSample carries the latest depth while it is no older than ``sensor_timeout``,
else None.

Sent: the vertical thrusters' command in ``SET_ACTUATOR_CONTROL_TARGET.controls[2]`` in
[-1, 1] (= cmd_vert / 100 %, + pushes down).
"""

from __future__ import annotations

import math

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.vehicle.config import HardwareConfig
from medusa_onboard.links.vehicle.pressure import pressure_to_depth

VERT = 2
"""Index of the vertical command in SET_ACTUATOR_CONTROL_TARGET.controls."""
_MSG = {"scaled_pressure2": mavlink.MAVLINK_MSG_ID_SCALED_PRESSURE2,
        "scaled_pressure": mavlink.MAVLINK_MSG_ID_SCALED_PRESSURE}


class PressureDepth:
    """The latest depth reading of a hardware link, from the configured pressure message."""

    def __init__(self, cfg: HardwareConfig) -> None:
        self._msgid = _MSG.get(cfg.pressure_source)
        self._surface = cfg.surface_pressure
        self._timeout = cfg.sensor_timeout
        self._last: tuple[float, float] | None = None  # (t, depth m)
        self.readings = 0
        self.bad_pressure = 0

    def take(self, t: float, m: mavlink.MAVLink_message) -> bool:
        """Handle ``m`` received at vehicle time ``t`` [s] if it is the pressure message;
        True when it was."""
        if self._msgid is None or m.get_msgId() != self._msgid:
            return False
        p = m.press_abs
        if not (math.isfinite(p) and p > 0.0):
            self.bad_pressure += 1
            return True
        self._last = (t, pressure_to_depth(p, self._surface))
        self.readings += 1
        return True

    def depth(self, t: float) -> float | None:
        """The depth [m, positive down] at vehicle time ``t``, None when stale or never."""
        last = self._last
        return None if last is None or t - last[0] > self._timeout else last[1]
