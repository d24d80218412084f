"""Per-vehicle configuration of the onboard daemon (``configs/vehicles/NAME.toml``).

One file per vehicle: who it is (``sysid``, ``role``), the default mission (a path relative
to the file), the geographic origin of the local frame, the daemon's timeouts, and one
table per *profile* selecting the link implementations, as DUNE does::

    [profile.sim]                      # SITL: lockstep with the world process
    vehicle = { kind = "hil" }         # medusa_onboard.links.vehicle.HilConfig (base_port = B)
    modem = { kind = "simulated" }     # medusa_onboard.links.modem.SimulatedModemConfig
    radio = { kind = "relay" }         # leaders: the world's radio relay
    gcs = { port = 14550 }             # GcsConfig

    [profile.hardware]
    vehicle = { kind = "hardware", port = "/dev/ttyUSB0" }   # HardwareConfig
    modem = { kind = "serial", port = "/dev/ttyUSB1" }       # SerialModemConfig or CAN
    radio = { kind = "udp", peers = ["192.168.1.3:14583"] }  # the other leader(s)
    gcs = { host = "192.168.1.10", bind_host = "0.0.0.0" }

    [security]                         # MAVLink 2 signing (medusa_onboard.links.signing)
    command_key = "keys/vehicle-2.key" # commands and parameter sets must be signed with it
    fleet_key = "keys/fleet.key"       # leaders: the surface radio's key
    state_dir = "state"                # replay-protection files (default: the log folder)

:func:`load_vehicle_config` validates the file (every profile in it, so a typo in the
profile not selected is caught too), then resolves the selected profile into
:class:`DaemonSettings`: concrete endpoints, with the sim profile's UDP ports derived from
the run's base port by :func:`sim_ports`. Errors are
:class:`~medusa_onboard.common.config.ConfigError` naming the file, the dotted key and the reason
(or the command-line flag, ``--port-base`` / ``--gcs-port``, when the flag is the culprit).

The SITL port layout is :mod:`medusa_onboard.links.sim_ports`: a run uses the block
``B .. B + run_block(ids) - 1`` (one block of 10 per system id 0..the largest of the
mission; :data:`RUN_PORTS` = 40 for ids up to 3, every mission without a fleet). The
vehicle's role is checked against the mission's plan where the plan is read
(:func:`medusa_onboard.daemon.role_core.check_role`), not here: no id is a role's constant;
:func:`port_base_range` and :func:`gcs_port_range` are the bounds ``--port-base`` and
``--gcs-port`` are checked against, taken from the config models so they have one place.

The simulated modem binds an ephemeral port (the world learns it from the modem's hello).
A mission with ``[sitl] modem = "evologics"`` gives the sim profile an EvoLogics S2C driver
instead (``EvologicsModemConfig``: TCP to the run's emulated modem at
``sim_ports(B, sysid).modem_tcp``, acoustic address = sysid, the mission's sound speed;
other driver keys from ``[profile.sim] evologics = { ... }``).

``[security]`` paths are relative to the config file; ``keys`` (the daemon's ``--keys DIR``)
replaces both key paths by ``DIR/vehicle-<sysid>.key`` and ``DIR/fleet.key``. The keys are
read here (:func:`~medusa_onboard.links.signing.read_key_file`): a missing or broken key
file is a ConfigError naming the config file, the key (``security.command_key``, or
``--keys``) and the reason with the key file's path. No ``command_key``: every command and
parameter set is refused. No ``fleet_key``: the leaders' radio is unsigned (a warning at
start).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Annotated, Any, Literal, NamedTuple

from pydantic import Field, ValidationError, field_validator

from medusa_onboard.common.config import ConfigError, Model, read_toml, validate
from medusa_onboard.common.geo import GeoOrigin
from medusa_onboard.daemon.profiles import HARDWARE, PROFILES, SIM
from medusa_onboard.links.modem import (
    CanModemConfig,
    EvologicsModemConfig,
    SerialModemConfig,
    SimulatedModemConfig,
    parse_modem_config,
)
from medusa_onboard.links.signing import fleet_key_path, read_key_file, vehicle_key_path
from medusa_onboard.links.sim_ports import ACOUSTIC_WORLD_OFFSET, SimPorts, run_block, sim_ports
from medusa_onboard.links.vehicle.config import HardwareConfig, HilConfig
from medusa_onboard.roles.plan import read_with_extends

Endpoint = tuple[str, int]

RUN_PORTS = run_block(range(4))
"""Ports of the block of a SITL run of ids 1..3 (40: ids 0 = world, 1, 2, 3), what every
mission without a fleet uses; a fleet's run uses ``run_block(plan.vehicle_ids)``, which the
orchestrator checks (``medusa-sitl run --port-base``); a daemon checks its own ports."""


def parse_endpoint(text: str) -> Endpoint:
    """``"host:port"`` (IPv4 address or name) -> (host, port); raises ValueError."""
    host, sep, port_s = text.rpartition(":")
    if not sep or not host:
        raise ValueError(f"endpoint {text!r} is not 'host:port'")
    try:
        port = int(port_s)
    except ValueError:
        raise ValueError(f"endpoint {text!r}: port is not an integer") from None
    if not 1 <= port <= 65535:
        raise ValueError(f"endpoint {text!r}: port must be in 1..65535")
    return host, port


# ---------------------------------------------------------------------- sections
class RelayRadioConfig(Model):
    """Sim profile: the surface radio goes through the world's relay (B + 3), which applies
    the mission's radio latency and loss; we bind B + 10 sysid + 3 on loopback."""

    kind: Literal["relay"] = "relay"


class UdpRadioConfig(Model):
    """Hardware profile: MEDUSA_COORDINATION datagrams straight to the other leader(s)."""

    kind: Literal["udp"] = "udp"
    bind_host: str = Field("0.0.0.0", min_length=1, description="address we bind")
    bind_port: int = Field(14583, ge=1, le=65535, description="UDP port we bind")
    peers: tuple[str, ...] = Field(
        ..., min_length=1, description="'host:port' of every other leader's radio"
    )

    @field_validator("peers")
    @classmethod
    def _peers(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        for p in v:
            parse_endpoint(p)
        return v


RadioConfig = Annotated[RelayRadioConfig | UdpRadioConfig, Field(discriminator="kind")]


class GcsRates(Model):
    """Rates of the periodic GCS messages [Hz of vehicle time]; 0 switches one off
    (:class:`medusa_onboard.links.gcs.StreamRates`)."""

    attitude: float = Field(2.0, ge=0, le=50, description="ATTITUDE [Hz]")
    position: float = Field(2.0, ge=0, le=50, description="GLOBAL_POSITION_INT [Hz]")
    gps_raw: float = Field(1.0, ge=0, le=50, description="GPS_RAW_INT [Hz]")
    vfr_hud: float = Field(2.0, ge=0, le=50, description="VFR_HUD [Hz]")
    sys_status: float = Field(1.0, ge=0, le=50, description="SYS_STATUS [Hz]")
    mission_current: float = Field(1.0, ge=0, le=50, description="MISSION_CURRENT [Hz]")
    named_values: float = Field(2.0, ge=0, le=50, description="NAMED_VALUE_FLOAT [Hz]")
    pressure: float = Field(1.0, ge=0, le=50,
                            description="SCALED_PRESSURE [Hz], sent only with a depth reading")


class GcsConfig(Model):
    """MAVLink link to ground stations over UDP (see :mod:`medusa_onboard.links.gcs`)."""

    enabled: bool = True
    host: str = Field("127.0.0.1", min_length=1, description="GCS address")
    port: int = Field(14550, ge=1, le=65535, description="GCS UDP port (QGC/MP: 14550)")
    bind_host: str = Field("127.0.0.1", min_length=1, description="address we bind")
    local_port: int = Field(0, ge=0, le=65535, description="our UDP port; 0 = ephemeral")
    follow_port_base: bool = Field(
        False, description="sim only: GCS at 127.0.0.1:B+4 and our end at B+10*sysid+4 "
        "instead of host/port/local_port (so parallel runs do not share a ground station)"
    )
    heartbeat_period: float = Field(1.0, gt=0, le=10, description="HEARTBEAT period [s, wall]")
    rates: GcsRates = GcsRates()
    also: tuple[str, ...] = Field(
        (), description="more ground stations ('host:port') that always get the telemetry"
    )
    allow_others: bool = Field(
        False, description="also send the telemetry to ground stations that sent us a valid "
        "frame (learnt), besides host:port; off: only the configured one"
    )
    max_peers: int = Field(
        4, ge=0, le=32, description="learnt ground stations at most (allow_others)"
    )
    peer_timeout: float = Field(
        10.0, gt=0, le=3600, description="a learnt ground station silent this long [s, wall] "
        "is dropped"
    )

    @field_validator("also")
    @classmethod
    def _also(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        for p in v:
            parse_endpoint(p)
        return v


class SimProfile(Model):
    """SITL links: HIL lockstep vehicle, simulated modem, radio relay."""

    vehicle: HilConfig = HilConfig()
    modem: dict[str, Any] = Field(
        default_factory=lambda: {"kind": "simulated"},
        description="SimulatedModemConfig without world_port (derived: B + 2)",
    )
    radio: RelayRadioConfig | None = None
    gcs: GcsConfig = GcsConfig()
    evologics: dict[str, Any] = Field(
        default_factory=dict, description="EvologicsModemConfig keys for a mission with "
        "[sitl] modem = \"evologics\" (timing, mode, ims_lead, ...); host, port, "
        "local_address and sound_speed are derived")


SIM_EVOLOGICS_DERIVED = ("kind", "transport", "host", "port", "local_address", "sound_speed")
"""EvologicsModemConfig keys the sim profile derives (the emulator's port from the base
port, the vehicle's sysid as its acoustic address, the mission's nominal sound speed)."""


def mission_modem(mission: Path) -> tuple[str, float]:
    """The mission's ``[sitl] modem`` (``simulated``, the default, or ``evologics``) and
    its nominal ``[channel] sound_speed`` [m/s]; ConfigError naming a bad one (a mission
    that cannot be read is left to the plan's loader, which names it)."""
    try:
        data = read_with_extends(mission)
    except (ConfigError, OSError, ValueError):
        return "simulated", 1500.0
    kind = data.get("sitl", {}).get("modem", "simulated")
    if kind not in ("simulated", "evologics"):
        raise ConfigError(mission, "sitl.modem", f"{kind!r}: 'simulated' or 'evologics'")
    speed = data.get("channel", {}).get("sound_speed", 1500.0)
    return kind, float(speed)


class HardwareProfile(Model):
    """Hardware links: serial MAVLink vehicle, serial or CAN modem, UDP radio to the peers."""

    vehicle: HardwareConfig
    modem: dict[str, Any] = Field(..., description="SerialModemConfig or CanModemConfig")
    radio: UdpRadioConfig | None = None
    gcs: GcsConfig = GcsConfig()
    control_rate: float = Field(
        10.0, gt=0, le=100, description="largest control tick rate [Hz]; a tick takes the "
        "ATTITUDE sample that arrives at least 0.9 / control_rate after the previous tick"
    )
    open_timeout: float = Field(
        5.0, gt=0, le=120, description="wall seconds to wait for the vehicle's serial port "
        "at start before giving up (exit 3)"
    )


class SecurityConfig(Model):
    """``[security]``: MAVLink 2 signing keys and where the replay protection is kept
    (paths relative to the vehicle config file)."""

    command_key: str | None = Field(
        None, min_length=1, description="this vehicle's key file: commands and parameter "
        "sets must be signed with it (absent: every one is refused)")
    fleet_key: str | None = Field(
        None, min_length=1, description="leaders: the surface radio's key file, shared by "
        "the leaders (absent: the radio is unsigned, with a warning at start)")
    state_dir: str | None = Field(
        None, min_length=1, description="folder of the replay-protection state files "
        "(default: the log folder, made absolute at start; a warning when that is the "
        "default logs/ of the current folder)")


class Profiles(Model):
    sim: SimProfile | None = None
    hardware: HardwareProfile | None = None


class VehicleFile(Model):
    """The tables of a vehicle config file."""

    sysid: int = Field(..., ge=1, le=255, description="MAVLink system id: a follower of the "
                       "mission's fleet.followers or a leader of its ranging.leaders")
    role: Literal["follower", "leader"]
    name: str | None = Field(
        None, min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$",
        description="log file names (NAME.tlog, NAME.log); default: the config file's stem",
    )
    mission: str = Field(..., min_length=1, description="default mission, relative to this file")
    origin: GeoOrigin = GeoOrigin()
    link_timeout: float = Field(
        5.0, gt=0, le=3600, description="sim: no sensor frame for this long [s, wall] after "
        "the first one = the world is gone: zero thrust, exit 4"
    )
    start_timeout: float = Field(
        60.0, gt=0, le=3600, description="sim: wall seconds to wait for the world's first "
        "sensor frame before exit 4"
    )
    flush_period: float = Field(
        1.0, gt=0, le=1.0, description="log files are flushed this often [s, wall]"
    )
    profile: Profiles
    security: SecurityConfig = SecurityConfig()

    @field_validator("profile")
    @classmethod
    def _some_profile(cls, p: Profiles) -> Profiles:
        if p.sim is None and p.hardware is None:
            raise ValueError("no profile: give [profile.sim] and/or [profile.hardware]")
        return p


def _field_range(model: type[Model], name: str, lo: int, hi: int) -> tuple[int, int]:
    """``(lo, hi)`` narrowed to the ``ge`` / ``le`` bounds of ``model.name``."""
    for bound in model.model_fields[name].metadata:
        lo = max(lo, getattr(bound, "ge", lo))
        hi = min(hi, getattr(bound, "le", hi))
    return lo, hi


def port_base_range() -> tuple[int, int]:
    """Smallest and largest base port B of a SITL run: ``HilConfig.base_port``'s bounds,
    and the whole block B .. B + RUN_PORTS - 1 within 1..65535."""
    return _field_range(HilConfig, "base_port", 1, 65536 - RUN_PORTS)


def gcs_port_range() -> tuple[int, int]:
    """Bounds of a GCS target port (``GcsConfig.port``)."""
    return _field_range(GcsConfig, "port", 1, 65535)


def link_timeout_range() -> tuple[float, float]:
    """``(lo, hi)`` [s, wall]: a link timeout must be > lo and <= hi (the bounds of
    ``VehicleFile.link_timeout``, which ``--link-timeout`` is checked against)."""
    lo, hi = 0.0, math.inf
    for bound in VehicleFile.model_fields["link_timeout"].metadata:
        lo = max(lo, getattr(bound, "gt", lo))
        hi = min(hi, getattr(bound, "le", hi))
    return lo, hi


def with_link_timeout(settings: DaemonSettings, link_timeout: float) -> DaemonSettings:
    """``settings`` with ``link_timeout`` [s, wall] instead of the config file's (the
    ``--link-timeout`` flag); ValueError outside :func:`link_timeout_range`."""
    lo, hi = link_timeout_range()
    if not lo < link_timeout <= hi:
        raise ValueError(f"link_timeout must be > {lo:g} and <= {hi:g} s, got {link_timeout}")
    return replace(settings, link_timeout=link_timeout)


# ---------------------------------------------------------------------- resolved
@dataclass(frozen=True)
class RadioEndpoints:
    """Where the surface radio binds and whom it sends to."""

    local: Endpoint
    peers: tuple[Endpoint, ...]


@dataclass(frozen=True)
class GcsEndpoints:
    """Where the GCS link binds, where it sends, and its rates."""

    local: Endpoint
    targets: tuple[Endpoint, ...]
    heartbeat_period: float
    rates: GcsRates
    allow_others: bool
    max_peers: int
    peer_timeout: float


@dataclass(frozen=True)
class DaemonSettings:
    """A vehicle config resolved for one profile: everything the daemon opens."""

    file: Path
    name: str
    sysid: int
    role: str
    profile: str
    mission: Path
    origin: GeoOrigin
    vehicle: HilConfig | HardwareConfig
    modem: SimulatedModemConfig | SerialModemConfig | CanModemConfig | EvologicsModemConfig
    radio: RadioEndpoints | None
    gcs: GcsEndpoints | None
    link_timeout: float
    start_timeout: float
    flush_period: float
    control_rate: float | None  # None: a tick per sample (lockstep)
    open_timeout: float
    ports: SimPorts | None
    command_key: bytes | None = None
    """This vehicle's signing key (commands, parameter sets); None: all refused."""
    command_key_file: Path | None = None
    fleet_key: bytes | None = None
    """The leaders' radio key; None: the radio is unsigned."""
    fleet_key_file: Path | None = None
    signing_state: Path | None = None
    """Folder of the replay-protection files (``[security] state_dir``); None until the
    daemon sets it to the log folder (:func:`with_signing_state`)."""
    signing_state_in_cwd: bool = False
    """The replay-protection folder is the default ``logs/`` of the current folder."""

    @property
    def lockstep(self) -> bool:
        """True in the sim profile: the world owns time, one tick per sensor frame."""
        return self.profile == SIM

    def summary(self) -> dict[str, Any]:
        """JSON-serialisable view, for the log's config event."""
        return {
            "file": str(self.file),
            "name": self.name,
            "sysid": self.sysid,
            "role": self.role,
            "profile": self.profile,
            "mission": str(self.mission),
            "origin": self.origin.model_dump(),
            "vehicle": self.vehicle.model_dump(),
            "modem": self.modem.model_dump(),
            "radio": None if self.radio is None else {
                "local": list(self.radio.local), "peers": [list(p) for p in self.radio.peers]},
            "gcs": None if self.gcs is None else {
                "local": list(self.gcs.local), "targets": [list(p) for p in self.gcs.targets]},
            "link_timeout": self.link_timeout,
            "start_timeout": self.start_timeout,
            "control_rate": self.control_rate,
            "ports": None if self.ports is None else self.ports.__dict__,
            "security": {  # the files, never the keys
                "command_key": None if self.command_key_file is None
                else str(self.command_key_file),
                "fleet_key": None if self.fleet_key_file is None else str(self.fleet_key_file),
                "state_dir": None if self.signing_state is None
                else str(self.signing_state)},
        }


def with_signing_state(settings: DaemonSettings, log_dir: Path,
                       default_log_dir: bool = False) -> DaemonSettings:
    """``settings`` with the replay-protection folder set: the config's ``state_dir``, or
    ``log_dir`` made absolute (``default_log_dir``: it is the daemon's default ``logs/`` of
    the current folder, which the daemon warns about at start)."""
    if settings.signing_state is not None:
        return settings
    return replace(settings, signing_state=Path(log_dir).resolve(),
                   signing_state_in_cwd=default_log_dir)


class _Keys(NamedTuple):
    command: bytes | None
    command_file: Path | None
    fleet: bytes | None
    fleet_file: Path | None


def _read_key(path: Path, file: Path, key: str) -> bytes:
    try:
        return read_key_file(path)
    except ValueError as e:
        raise ConfigError(file, key, str(e)) from None


def _keys(vf: VehicleFile, file: Path, keys: Path | None) -> _Keys:
    """The signing keys of ``[security]``, or of the ``--keys`` folder (ConfigError)."""
    if keys is not None:
        command_file: Path | None = vehicle_key_path(keys, vf.sysid)
        fleet_file = fleet_key_path(keys) if vf.role == "leader" else None
        where_c = where_f = "--keys"
    else:
        sec = vf.security
        if sec.fleet_key is not None and vf.role != "leader":
            raise ConfigError(file, "security.fleet_key", "the follower has no surface radio")
        command_file = None if sec.command_key is None else file.parent / sec.command_key
        fleet_file = None if sec.fleet_key is None else file.parent / sec.fleet_key
        where_c, where_f = "security.command_key", "security.fleet_key"
    return _Keys(
        None if command_file is None else _read_key(command_file, file, where_c),
        command_file,
        None if fleet_file is None else _read_key(fleet_file, file, where_f),
        fleet_file,
    )


def _modem(data: dict[str, Any], file: Path, key: str) -> Any:
    try:
        return parse_modem_config(data)
    except ValidationError as e:
        err = e.errors()[0]
        loc = ".".join(str(p) for p in err["loc"])
        # the discriminated union prefixes the location with the kind's tag
        kind = data.get("kind")
        if isinstance(kind, str) and loc.startswith(kind + "."):
            loc = loc[len(kind) + 1:]
        elif isinstance(kind, str) and loc == kind:
            loc = ""
        raise ConfigError(file, f"{key}.{loc}" if loc else key, err["msg"]) from None


def _gcs(cfg: GcsConfig, ports: SimPorts | None, file: Path, key: str,
         gcs_port: int | None) -> GcsEndpoints | None:
    """The GCS endpoints; ``gcs_port`` (``--gcs-port``) replaces the target's port."""
    if not cfg.enabled:
        if gcs_port is not None:
            raise ConfigError(file, "--gcs-port", f"the GCS link is disabled ({key}.enabled)")
        return None
    if cfg.follow_port_base:
        if ports is None:
            raise ConfigError(file, f"{key}.follow_port_base", "only for the sim profile")
        local: Endpoint = ("127.0.0.1", ports.gcs_local)
        target: Endpoint = ("127.0.0.1", ports.gcs_monitor)
    else:
        local = (cfg.bind_host, cfg.local_port)
        target = (cfg.host, cfg.port)
    if gcs_port is not None:
        target = (target[0], gcs_port)
    targets = (target, *(parse_endpoint(a) for a in cfg.also))
    return GcsEndpoints(local, targets, cfg.heartbeat_period, cfg.rates, cfg.allow_others,
                        cfg.max_peers, cfg.peer_timeout)


class _Links(NamedTuple):
    """One profile's links, resolved."""

    vehicle: HilConfig | HardwareConfig
    modem: SimulatedModemConfig | SerialModemConfig | CanModemConfig | EvologicsModemConfig
    radio: RadioEndpoints | None
    gcs: GcsEndpoints | None
    ports: SimPorts | None


def _resolve_sim(vf: VehicleFile, p: SimProfile, file: Path, port_base: int | None,
                 gcs_port: int | None, mission: Path | None = None) -> _Links:
    key = "profile.sim"
    base = p.vehicle.base_port if port_base is None else port_base
    vehicle = p.vehicle
    if port_base is not None:
        vehicle = validate(HilConfig, {**p.vehicle.model_dump(), "base_port": port_base},
                           file, f"{key}.vehicle")
    try:
        ports = sim_ports(base, vf.sysid)
    except ValueError as e:
        raise ConfigError(file, f"{key}.vehicle.base_port", str(e)) from None
    data = dict(p.modem)
    if "world_port" in data:
        raise ConfigError(file, f"{key}.modem.world_port",
                          f"is derived from the base port (B + {ACOUSTIC_WORLD_OFFSET}); "
                          "do not set it")
    if data.setdefault("kind", "simulated") != "simulated":
        raise ConfigError(file, f"{key}.modem.kind", "the sim profile needs kind 'simulated'")
    data["world_port"] = ports.acoustic_world
    modem = _modem(data, file, f"{key}.modem")
    kind, sound_speed = ("simulated", 0.0) if mission is None else mission_modem(mission)
    if kind == "evologics":  # the run's emulated S2C (sitl.emulator) at its TCP port
        given = [k for k in SIM_EVOLOGICS_DERIVED if k in p.evologics]
        if given:
            raise ConfigError(file, f"{key}.evologics.{given[0]}", "is derived in the sim "
                              "profile; do not set it")
        modem = _modem({**p.evologics, "kind": "evologics",
                        "transport": "tcp", "host": "127.0.0.1", "port": ports.modem_tcp,
                        "local_address": vf.sysid, "sound_speed": round(sound_speed)},
                       file, f"{key}.evologics")
    radio = None
    if p.radio is not None:
        radio = RadioEndpoints(("127.0.0.1", ports.radio), (("127.0.0.1", ports.radio_relay),))
    return _Links(vehicle, modem, radio, _gcs(p.gcs, ports, file, f"{key}.gcs", gcs_port), ports)


def _resolve_hardware(p: HardwareProfile, file: Path, gcs_port: int | None) -> _Links:
    key = "profile.hardware"
    modem = _modem(p.modem, file, f"{key}.modem")
    if not isinstance(modem, SerialModemConfig | CanModemConfig | EvologicsModemConfig):
        raise ConfigError(file, f"{key}.modem.kind", "the hardware profile needs kind "
                          "'serial', 'can' or 'evologics'")
    radio = None
    if p.radio is not None:
        peers = tuple(parse_endpoint(s) for s in p.radio.peers)
        radio = RadioEndpoints((p.radio.bind_host, p.radio.bind_port), peers)
    return _Links(p.vehicle, modem, radio, _gcs(p.gcs, None, file, f"{key}.gcs", gcs_port),
                  None)


def load_vehicle_config(
    path: str | Path,
    profile: str = SIM,
    port_base: int | None = None,
    mission: str | Path | None = None,
    gcs_port: int | None = None,
    keys: str | Path | None = None,
) -> DaemonSettings:
    """Read, validate and resolve a vehicle config for ``profile``.

    ``port_base`` (sim only) replaces ``profile.sim.vehicle.base_port``; ``mission``
    (relative to the working directory) replaces the file's default mission (relative to
    the file); ``gcs_port`` replaces the GCS target's UDP port (``gcs.port``, or B + 4 with
    ``follow_port_base``), the host staying the config's; ``keys`` (a folder) replaces the
    ``[security]`` key files. Reads the keys. Raises ConfigError.
    """
    file = Path(path)
    vf = validate(VehicleFile, read_toml(file), file)
    if profile not in PROFILES:
        raise ConfigError(file, "profile", f"unknown profile {profile!r} (sim or hardware)")
    # resolve every profile present, so that errors in the other one surface now too
    resolved: dict[str, _Links] = {}
    mission_path = Path(mission) if mission is not None else file.parent / vf.mission
    if vf.profile.sim is not None:
        mine = profile == SIM
        resolved[SIM] = _resolve_sim(vf, vf.profile.sim, file, port_base if mine else None,
                                     gcs_port if mine else None, mission_path if mine else None)
    if vf.profile.hardware is not None:
        resolved[HARDWARE] = _resolve_hardware(vf.profile.hardware, file,
                                               gcs_port if profile == HARDWARE else None)
    if profile not in resolved:
        raise ConfigError(file, f"profile.{profile}", "missing: the file has no such profile")
    if port_base is not None and profile != SIM:
        raise ConfigError(file, "--port-base", "only for the sim profile")
    is_leader = vf.role == "leader"
    for name, each in resolved.items():
        if is_leader and each.radio is None:
            raise ConfigError(file, f"profile.{name}.radio", "a leader needs the surface radio")
        if not is_leader and each.radio is not None:
            raise ConfigError(file, f"profile.{name}.radio", "the follower has no surface radio")
    links = resolved[profile]
    hw = vf.profile.hardware if profile == HARDWARE else None
    ks = _keys(vf, file, None if keys is None else Path(keys))
    state = vf.security.state_dir
    return DaemonSettings(
        file=file,
        name=vf.name or file.stem,
        sysid=vf.sysid,
        role=vf.role,
        profile=profile,
        mission=mission_path,
        origin=vf.origin,
        vehicle=links.vehicle,
        modem=links.modem,
        radio=links.radio,
        gcs=links.gcs,
        link_timeout=vf.link_timeout,
        start_timeout=vf.start_timeout,
        flush_period=vf.flush_period,
        control_rate=hw.control_rate if hw is not None else None,
        open_timeout=hw.open_timeout if hw is not None else math.inf,
        ports=links.ports,
        command_key=ks.command,
        command_key_file=ks.command_file,
        fleet_key=ks.fleet,
        fleet_key_file=ks.fleet_file,
        signing_state=None if state is None else file.parent / state,
    )

