"""The depth part of the HIL protocol (:mod:`medusa_onboard.links.vehicle.hil`), both ends.

World -> vehicle: the follower's pressure-depth reading z [m, positive down] in
``HIL_SENSOR.abs_pressure`` [hPa] = :func:`~.pressure.depth_to_pressure` (z) (standard
surface pressure), with the ``HIL_SENSOR_UPDATED_ABS_PRESSURE`` bit of ``fields_updated``
set; without the bit (a leader, a lost sensor) the vehicle has no reading
(``NavSample.depth`` None). A flagged pressure that is not finite or not positive makes
the frame malformed. float32 on the wire: about 1e-6 m at 100 m.

Vehicle -> world: the vertical thrusters' command in ``HIL_ACTUATOR_CONTROLS.controls[2]``
in [-1, 1] (= cmd_vert / 100 %, + pushes down); 0 on a surface vehicle.
"""

from __future__ import annotations

import math

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.vehicle.pressure import depth_to_pressure, pressure_to_depth

ABS_PRESSURE = mavlink.HIL_SENSOR_UPDATED_ABS_PRESSURE
VERT = 2
"""Index of the vertical command in HIL_ACTUATOR_CONTROLS.controls."""


def encode_depth(depth: float | None) -> tuple[float, int]:
    """(abs_pressure [hPa], extra ``fields_updated`` bits) of a depth reading or None."""
    return (0.0, 0) if depth is None else (depth_to_pressure(depth), ABS_PRESSURE)


def depth_valid(m: mavlink.MAVLink_hil_sensor_message) -> bool:
    """The frame's pressure is usable or not flagged (False: a malformed frame)."""
    return not m.fields_updated & ABS_PRESSURE or (
        math.isfinite(m.abs_pressure) and m.abs_pressure > 0.0)


def decode_depth(m: mavlink.MAVLink_hil_sensor_message) -> float | None:
    """The depth [m] a valid HIL_SENSOR carries, or None without the pressure bit."""
    return pressure_to_depth(m.abs_pressure) if m.fields_updated & ABS_PRESSURE else None
