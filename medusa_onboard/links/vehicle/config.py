"""Configs of the vehicle interfaces and the HIL port rule: cheap to import.

Everything a config file or a port computation needs, without the MAVLink dialect or the
interfaces themselves (``hil``, ``hardware``), so validating a vehicle config or computing a
run's ports costs no more than pydantic.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from medusa_onboard.common.backoff import ReopenConfig
from medusa_onboard.common.config import Model

PORT_STRIDE = 10
"""Ports per vehicle in a run's port block: sysid s uses base + 10 s ... base + 10 s + 9."""
HIL_WORLD_OFFSET = 0
HIL_VEHICLE_OFFSET = 1


def hil_ports(base_port: int, sysid: int) -> tuple[int, int]:
    """(world port, vehicle port) of the HIL link of vehicle ``sysid`` in a run."""
    block = base_port + PORT_STRIDE * sysid
    return block + HIL_WORLD_OFFSET, block + HIL_VEHICLE_OFFSET


class HilConfig(Model):
    """The SITL vehicle link (``kind = "hil"``)."""

    kind: Literal["hil"] = "hil"
    base_port: int = Field(14600, ge=1024, le=65000, description="run's port block base")
    heartbeat_period: float = Field(1.0, gt=0, description="HEARTBEAT period [s, simulated]")
    gnss_timeout: float = Field(1.0, gt=0, description="a leader's fix is used this long [s]")
    queue_size: int = Field(64, ge=1, description="samples buffered for a slow consumer")


class HardwareConfig(ReopenConfig):
    """The link to the low-level controller (``kind = "hardware"``)."""

    kind: Literal["hardware"] = "hardware"
    port: str = Field("/dev/ttyUSB0", min_length=1, description="serial device path")
    baudrate: int = Field(115200, gt=0)
    target_system: int | None = Field(None, ge=1, le=255, description="LLC sysid (None: ours)")
    target_component: int = Field(1, ge=0, le=255, description="LLC component (AUTOPILOT1)")
    own_component: int = Field(191, ge=1, le=255, description="ours (ONBOARD_COMPUTER)")
    watchdog_timeout: float = Field(1.0, gt=0, description="LLC heartbeat timeout [s]")
    heartbeat_period: float = Field(1.0, gt=0, description="our HEARTBEAT period [s]")
    sensor_timeout: float = Field(1.0, gt=0, description="max age of combined values [s]")
    position_source: Literal["global_position_int", "gps_raw_int"] = "global_position_int"
    stw_source: Literal["named_value_float", "vfr_hud"] = "named_value_float"
    stw_name: str = Field("STW", min_length=1, max_length=10)
    yaw_rate_source: Literal["attitude", "scaled_imu"] = "attitude"
    pressure_source: Literal["scaled_pressure2", "scaled_pressure", "none"] = Field(
        "scaled_pressure2", description="the depth sensor's press_abs: SCALED_PRESSURE2 "
        "(ArduSub's external depth sensor), SCALED_PRESSURE, or none (no depth sensor)")
    surface_pressure: float = Field(
        1013.25, gt=500.0, lt=1500.0, description="absolute pressure at the surface [hPa], "
        "the zero of depth")
    time_source: Literal["system_time", "gps_raw_int", "host", "vehicle"] = Field(
        "system_time",
        description="the leaders' common clock (coordination stamps): 'system_time' = the "
        "LLC's SYSTEM_TIME.time_unix_usec (UTC from its GNSS), 'gps_raw_int' = "
        "GPS_RAW_INT.time_usec where the LLC sends a Unix-epoch time there, 'host' = this "
        "computer's real-time clock (only if NTP/chrony/PTP keeps it synchronised), "
        "'vehicle' = the daemon's own clock since start (the behaviour before issue 9: "
        "leaders started apart coordinate apart; bench tests only)",
    )
    queue_size: int = Field(64, ge=1, description="samples buffered for a slow consumer")


VehicleConfig = Annotated[HilConfig | HardwareConfig, Field(discriminator="kind")]
"""The ``vehicle`` table of a profile: the implementation selected by ``kind``."""
