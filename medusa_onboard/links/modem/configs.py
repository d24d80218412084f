"""Configuration of every modem driver: one pydantic model per ``kind``.

:data:`ModemConfig` is the discriminated union over ``kind`` (use it as a field type; a
TOML table ``modem = { kind = "serial", ... }`` becomes the model its kind names). A new
modem adds its model here and one line to :data:`medusa_onboard.links.modem.registry.BACKENDS`.
The vehicle's MAVLink system id is not part of a modem config (it is a vehicle setting,
kept in one place); :func:`medusa_onboard.links.modem.registry.make_driver` takes it as an
argument. Pure data: importing this module imports no driver and no transport library.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, TypeAdapter, model_validator

from medusa_onboard.common.backoff import ReopenConfig
from medusa_onboard.common.config import Model

LOCKSTEP_FRAME = 0.1
"""The lockstep SITL's sensor frame [s] (the world's 10 Hz): a transmission is handed to
the driver in the frame before it starts."""


class ModemConfigBase(Model):
    """Settings shared by every driver."""

    rx_queue: int = Field(
        64, ge=1, le=100_000, description="received packets buffered for the consumer; "
        "when full the oldest is dropped (counted in LinkReport.rx_dropped)"
    )

    @property
    def handover(self) -> float:
        """Lockstep SITL: how long before its start a transmission is handed to the
        driver [s] (the daemon's frame): in the frame before it starts."""
        return LOCKSTEP_FRAME

    @property
    def ping_lead(self) -> float:
        """How long before its slot the follower asks for a ping [s] so that it leaves at
        exactly the slot's start: 0 for a driver that sends when asked."""
        return 0.0


class SimulatedModemConfig(ModemConfigBase):
    """SITL modem: UDP on loopback to the world's acoustic channel (see ``simulated.py``)."""

    kind: Literal["simulated"] = "simulated"
    world_host: Literal["127.0.0.1"] = Field(
        "127.0.0.1", description="the world's acoustic endpoint: loopback only"
    )
    world_port: int = Field(
        ..., ge=1, le=65535, description="UDP port of the world's AcousticLinkServer "
        "(no default: derived from the run's base port)"
    )
    local_port: int = Field(0, ge=0, le=65535, description="our UDP port; 0 = ephemeral")
    frame_period: float = Field(
        LOCKSTEP_FRAME, gt=0.0, description="lockstep sensor period [s]: a transmission "
        "is handed to the world at the last step not after its start time"
    )
    hello_interval: float = Field(
        0.5, gt=0.0, description="real seconds between hellos until the world answers"
    )

    @property
    def handover(self) -> float:
        """Handed to the world at the last step not after its start."""
        return self.frame_period


class SerialModemConfig(ModemConfigBase, ReopenConfig):
    """Transparent acoustic modem on a serial port (see ``serial.py``)."""

    kind: Literal["serial"] = "serial"
    port: str = Field("/dev/ttyUSB0", min_length=1, description="serial device path")
    baudrate: int = Field(9600, gt=0, description="serial line rate [bit/s]")
    bit_rate: float = Field(
        500.0, gt=0.0, description="acoustic bit rate [bit/s] (default: the simulated "
        "channel's); transmit pacing and the default inter-byte gap follow from it"
    )
    inter_byte_gap: float | None = Field(
        None, gt=0.0, description="silence that ends a received packet [s]; default "
        "max(20 ms, 3 byte-times at bit_rate)"
    )
    rx_latency: float = Field(
        0.0, ge=0.0, le=10.0, description="modem delay from acoustic reception start to "
        "its first byte on the serial line [s]; t_rx_start = t_first_byte - rx_latency"
    )
    tx_latency: float = Field(
        0.0, ge=0.0, le=10.0, description="modem delay from the first byte written to "
        "the acoustic transmission start [s]; writing starts this much before t_send"
    )
    tx_buffer: int = Field(
        1, ge=1, le=4096, description="bytes the driver may write ahead of the modem's "
        "acoustic output (the modem's input buffer)"
    )

    @property
    def byte_time(self) -> float:
        """Acoustic airtime of one byte [s]."""
        return 8.0 / self.bit_rate

    @property
    def gap(self) -> float:
        """Effective inter-byte gap that ends a received packet [s]."""
        if self.inter_byte_gap is not None:
            return self.inter_byte_gap
        return max(0.02, 3.0 * self.byte_time)


BusKwarg = str | int | float | bool


class CanModemConfig(ModemConfigBase, ReopenConfig):
    """Modem behind a CAN bus, packets carried with ISO-TP (see ``can.py``)."""

    kind: Literal["can"] = "can"
    interface: str = Field("socketcan", min_length=1, description="python-can interface")
    channel: str = Field("can0", min_length=1, description="python-can channel")
    bus_kwargs: dict[str, BusKwarg] = Field(
        default_factory=dict, description="extra keyword arguments for can.Bus"
    )
    txid: int = Field(0x100, ge=0, le=0x7FF, description="ISO-TP id we send on (11-bit)")
    rxid: int = Field(0x101, ge=0, le=0x7FF, description="ISO-TP id we receive (11-bit)")
    stmin: int = Field(
        0, ge=0, le=127, description="ISO-TP separation time we ask of the sender [ms]"
    )
    blocksize: int = Field(8, ge=0, le=255, description="ISO-TP block size we ask for")
    tx_padding: int | None = Field(None, ge=0, le=255, description="pad CAN frames to 8")
    isotp_timeout: float = Field(
        1.0, gt=0.0, le=60.0, description="ISO-TP flow-control and consecutive-frame timeout [s]"
    )
    rx_latency: float = Field(
        0.0, ge=0.0, le=10.0, description="modem delay from acoustic reception start to "
        "the first CAN frame of the packet [s]"
    )
    tx_latency: float = Field(
        0.0, ge=0.0, le=10.0, description="modem delay from handing over a packet to the "
        "acoustic transmission start [s]"
    )
    use_bus_timestamps: bool = Field(
        True, description="date frames by the interface's timestamp (else by arrival in "
        "the driver)"
    )
    max_timestamp_age: float = Field(
        1.0, gt=0.0, description="bus timestamps older than this (or in the future) are "
        "distrusted and the arrival time is used [s]"
    )
    @model_validator(mode="after")
    def _check(self) -> CanModemConfig:
        if self.txid == self.rxid:
            raise ValueError("txid and rxid must differ")
        if self.interface == "udp_multicast" and self.bus_kwargs.get("hop_limit", 0) != 0:
            raise ValueError(
                "udp_multicast is for tests on one machine: hop_limit must be 0 so that no "
                "frame leaves the host"
            )
        return self


class EvologicsModemConfig(ModemConfigBase, ReopenConfig):
    """EvoLogics S2C modem spoken to in its AT command set (see ``evologics/driver.py``)."""

    kind: Literal["evologics"] = "evologics"
    transport: Literal["tcp", "serial"] = Field(
        "tcp", description="the modem's Ethernet port (TCP) or its RS-232 line"
    )
    host: str = Field(
        "192.168.0.209", min_length=1, description="modem IP address (transport tcp)"
    )
    port: int = Field(9200, ge=1, le=65535, description="modem TCP port (transport tcp)")
    serial_port: str = Field(
        "/dev/ttyUSB0", min_length=1, description="serial device (transport serial)"
    )
    baudrate: int = Field(19200, gt=0, description="serial line rate [bit/s]")
    local_address: int = Field(
        ..., ge=1, le=254, description="the modem's acoustic address (AT!AL), set and "
        "read back at start"
    )
    destination: int = Field(
        255, ge=1, le=255, description="acoustic address every packet is sent to (255: "
        "broadcast; the MAVLink frames inside carry their own target)"
    )
    sound_speed: int = Field(
        1500, ge=1300, le=1700, description="sound speed the modem uses (AT!CA) [m/s]"
    )
    source_level: int = Field(
        3, ge=0, le=3, description="source level (AT!L): 0 the loudest, 3 the quietest"
    )
    mode: Literal["command", "data"] = Field(
        "command", description="the interface's mode: command (plain AT lines) or data "
        "(commands escaped with +++AT, answers in back escapes)"
    )
    timing: Literal["modem", "host"] = Field(
        "modem", description="modem: synchronous IMs and the modem's microsecond stamps "
        "(modem_clock); host: plain IMs dated by the host on arrival (for comparison)"
    )
    ims_lead: float = Field(
        0.2, ge=LOCKSTEP_FRAME, le=10.0, description="how far ahead of its start a "
        "synchronous IM is handed to the modem, and the earliest it may start after now "
        "[s] (at least the lockstep frame, 0.1 s)"
    )
    command_timeout: float = Field(
        1.0, gt=0.0, le=30.0, description="wait for a command's answer [s]"
    )
    busy_retries: int = Field(
        3, ge=0, le=20, description="retries of a command answered BUSY, then dropped"
    )
    busy_delay: float = Field(0.1, gt=0.0, le=5.0, description="wait before a retry [s]")
    clock_period: float = Field(
        5.0, gt=0.0, le=3600.0, description="period of the modem clock reads (AT?CLOCK) "
        "that keep the host <-> modem clock map [s]"
    )
    connect_timeout: float = Field(
        3.0, gt=0.0, le=60.0, description="a TCP connect's timeout, and how long the first "
        "connection is retried at start before the link counts as down [s]"
    )

    @property
    def eol(self) -> bytes:
        """End of a command line: LF on the Ethernet port, CR on the serial line."""
        return b"\n" if self.transport == "tcp" else b"\r"

    @property
    def where(self) -> str:
        """Where the modem is, for messages."""
        return (f"{self.host}:{self.port}" if self.transport == "tcp"
                else self.serial_port)

    @property
    def handover(self) -> float:
        """A synchronous IM is written ``ims_lead`` before its start; in lockstep SITL the
        daemon hands it to the driver one frame before that."""
        return self.ims_lead + LOCKSTEP_FRAME

    @property
    def ping_lead(self) -> float:
        """On the modem's clock a ping asked for :attr:`handover` before its slot leaves
        at exactly the slot's start, as on the simulated modem; host timing sends when
        asked."""
        return self.handover if self.timing == "modem" else 0.0


ModemConfig = Annotated[
    SimulatedModemConfig | SerialModemConfig | CanModemConfig | EvologicsModemConfig,
    Field(discriminator="kind"),
]
"""Any modem config, chosen by its ``kind`` field (use as a pydantic field type)."""

_MODEM_CONFIG_ADAPTER: TypeAdapter[Any] = TypeAdapter(ModemConfig)


def parse_modem_config(
    data: dict[str, Any],
) -> SimulatedModemConfig | SerialModemConfig | CanModemConfig | EvologicsModemConfig:
    """Validate a modem config dict (e.g. a TOML table) into the model its ``kind`` names.

    Raises pydantic.ValidationError (wrap with ``config.validate`` for file/key messages).
    """
    return _MODEM_CONFIG_ADAPTER.validate_python(data)
