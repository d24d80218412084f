"""The vehicle's MAVLink link to ground stations: telemetry, parameters, commands.

- ``link``: :class:`GcsLink`, the UDP socket, what is received and answered;
- ``stream``: the periodic messages and their rates;
- ``sea_pressure``: depth <-> absolute pressure of sea water (SCALED_PRESSURE);
- ``commands``: MAVLink commands -> the role cores' commands, results -> MAV_RESULT;
- ``mission``: the centre path served as a read-only mission, the progress along it;
- ``peers``: where the telemetry goes (configured ground stations, learnt ones).
"""

from medusa_onboard.links.gcs.link import (
    ACTIVE,
    CRITICAL,
    POWEROFF,
    STANDBY,
    GcsHandler,
    GcsLink,
)
from medusa_onboard.links.gcs.mission import PathMission
from medusa_onboard.links.gcs.stream import StreamRates, VehicleStatus

__all__ = ["ACTIVE", "CRITICAL", "POWEROFF", "STANDBY", "GcsHandler", "GcsLink",
           "PathMission", "StreamRates", "VehicleStatus"]
