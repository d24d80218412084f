"""Mission files: everything a simulated run needs, in TOML, validated.

A mission names the centre path, the formation, the leaders' speed, the acoustic channel,
sensors, current, the follower's start, the seed, duration, settle time and the pass
criteria. New missions need no code. Tuning of the onboard cores can be overridden per
mission under ``[follower.core]`` and ``[leaders.core]`` (same keys as the vehicle configs).

:meth:`LoadedMission.resolved_toml` writes a loaded mission back as one self-contained TOML
file (the ``extends`` chain merged, the seed in use written out): a run folder keeps it as
``mission.toml``, and loading that file gives the same mission, value for value.
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path
from typing import Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator

from medusa_onboard.acoustics.messages import LEADER_FRAME_BYTES
from medusa_onboard.acoustics.scheme_config import RangingPlan
from medusa_onboard.common.config import ConfigError, Model, validate
from medusa_onboard.control.vehicle_model import VehicleModel
from medusa_onboard.guidance.paths import PathConfig
from medusa_onboard.roles.plan import (
    FleetFollower,
    FleetSpec,
    FormationSpec,
    Transducers,
    deep_merge,
    plan_from_tables,
    read_with_extends,
)
from sitl.faults import Fault, target_problem
from sitl.physics.channel import ChannelConfig

PING_FRAME_BYTES = 15
"""The longest MEDUSA_RANGE_PING frame at the surface: with the mode byte [bytes]."""
PING_DEPTH_FRAME_BYTES = 16
"""With the depth byte too (a diving follower, tests/test_depth_ping.py) [bytes]."""
REPLY_FRAME_BYTES = 16
"""The longest MEDUSA_RANGE_REPLY the simulated modems send: with the crab byte [bytes]."""


class FollowerStart(Model):
    """Follower start relative to its goal x_d, in the path frame at the start of the path."""

    along: float = Field(0.0, description="[m] + = ahead of the goal")
    lateral: float = Field(0.0, description="[m] + = starboard of the goal")
    heading_deg: float = Field(0.0, ge=-180, le=180, description="offset from path heading [deg]")
    random_offset_max: float = Field(
        0.0, ge=0, description="adds a seeded uniform random offset up to this radius [m]"
    )
    random_heading_max_deg: float = Field(
        0.0, ge=0, le=180, description="adds a seeded uniform random heading offset [deg]"
    )


class FollowerSection(Model):
    start: FollowerStart = FollowerStart()
    start_depth: float = Field(
        0.0, ge=0, le=1000, description="the follower's depth at the start [m, positive down]")
    core: dict = Field(default_factory=dict, description="FollowerConfig overrides")


class FleetFollowerSection(FleetFollower):
    """A ``[[fleet.followers]]`` entry: the plan's keys (id, slot, core) and the world's."""

    start: FollowerStart | None = Field(None, description="start relative to its slot's "
                                        "goal; none: [follower.start]")
    start_depth: float | None = Field(None, ge=0, le=1000, description="depth at the start "
                                      "[m, positive down]; none: [follower].start_depth")
    clock_drift_ppm: float = Field(0.0, ge=-100, le=100, description="its clock's rate "
                                   "error [ppm] (+ = fast), simulated by the world; set "
                                   "at the surface at the start")


class FleetSection(FleetSpec):
    """``[fleet]`` (:class:`medusa_onboard.roles.plan.FleetSpec`, with the world's keys)."""

    followers: tuple[FleetFollowerSection, ...] = Field(
        (FleetFollowerSection(id=1),), min_length=1, description="the followers, in the "
        "channel's order")


class LeadersSection(Model):
    core: dict = Field(default_factory=dict, description="LeaderCoreConfig overrides")


class Current(Model):
    north: float = Field(0.0, ge=-1.0, le=1.0, description="[m/s]")
    east: float = Field(0.0, ge=-1.0, le=1.0, description="[m/s]")


class Sensors(Model):
    heading_sigma_deg: float = Field(0.5, ge=0, description="compass noise [deg]")
    yaw_rate_sigma_deg: float = Field(0.2, ge=0, description="gyro noise [deg/s]")
    speed_sigma: float = Field(0.02, ge=0, description="DVL surge-speed noise [m/s]")
    gps_sigma: float = Field(0.1, ge=0, description="leader GNSS noise per axis [m]")
    rate: float = Field(10.0, gt=0, le=100, description="sensor and control rate [Hz]")
    depth_sigma: float = Field(0.02, ge=0, description="follower pressure-depth noise [m]")
    depth_offset: float = Field(
        0.0, ge=-10, le=10, description="follower pressure-depth fixed error [m]")
    depth_rate: float = Field(
        10.0, gt=0, le=100, description="pressure-depth readings per second [Hz]; held "
        "between readings (at most one new reading per sensor period)")


class Radio(Model):
    latency: float = Field(0.05, ge=0, description="surface radio delivery delay [s]")
    loss_prob: float = Field(0.0, ge=0, lt=1, description="independent loss per message")


class Criteria(Model):
    """Pass criteria on ground truth after ``settle_time`` (metres)."""

    eps_max: float | None = Field(None, gt=0)
    eps_rms: float | None = Field(None, gt=0)
    delta_max: float | None = Field(None, gt=0)
    delta_p95: float | None = Field(None, gt=0)
    require_converged: bool = True
    require_following: bool = True
    following_fraction_min: float = Field(0.95, gt=0, le=1, description="of time in formation")
    converge_tol: float = Field(2.0, gt=0, description="|eps|,|delta| bound for 'converged' [m]")
    converge_window: float = Field(60.0, gt=0, description="over the last this many s [s]")


class EvologicsSection(Model):
    """``[sitl.evologics]``: the emulated EvoLogics S2C modems of a run with ``[sitl]
    modem = "evologics"`` (one per vehicle, :mod:`sitl.emulator`), by vehicle sysid."""

    clock_offset: dict[int, float] = Field(
        default_factory=dict, description="each modem's clock reading at the run's start "
        "[s] (its time since power-up; missing: 0)")
    clock_drift_ppm: dict[int, float] = Field(
        default_factory=dict, description="each modem clock's rate error [ppm] (+ = fast; "
        "missing: 0)")
    boot_time: float = Field(
        3.0, ge=0, le=120, description="an emulated reboot (ATZ0) keeps the modem away "
        "this long [s, mission time]")
    ack_timeout: float = Field(
        3.0, gt=0, le=60, description="an acknowledged IM without its ack this long "
        "after its end is FAILEDIM [s]")
    reboot_at: dict[int, list[float]] = Field(
        default_factory=dict, description="a fault: each modem reboots at these mission "
        "times [s] (its host's connection drops, its clock starts again from 0)")

    @field_validator("clock_offset", "clock_drift_ppm", "reboot_at")
    @classmethod
    def _by_sysid(cls, v: dict, info: ValidationInfo) -> dict:
        for k, x in v.items():
            xs = x if isinstance(x, list) else [x]
            if not 1 <= k <= 255 or not all(math.isfinite(y) for y in xs):
                raise ValueError(f"{k}: keys are vehicle sysids 1..255, values finite")
            if info.field_name != "clock_drift_ppm" and any(y < 0 for y in xs):
                raise ValueError(f"{k}: a clock reading or a time below 0 (the power-up)")
        return v


class SitlSection(Model):
    """``[sitl]``: how ``medusa-sitl run`` watches its processes (``simulate`` ignores it).

    Wall-clock bounds are wall seconds: in lockstep simulated time stands still while the
    world waits. The daemons are started with a link timeout longer than every one of them
    (:func:`daemon_link_timeout`), so the world or the orchestrator decides, and names the
    process, before a daemon gives up on its own.
    """

    answer_timeout: float = Field(
        10.0, gt=0, le=600, description="the world waits this long for a vehicle's answer "
        "before it names the vehicle and ends the run (exit 4) [s, wall]")
    watchdog_timeout: float = Field(
        10.0, gt=0, le=600, description="no line from the world for this long: the "
        "orchestrator names the world frozen and stops the run [s, wall]")
    startup_timeout: float = Field(
        30.0, gt=0, le=600, description="the world waits this long for a (re)started "
        "daemon's first answer [s, wall]")
    restart_on_death: bool = Field(
        False, description="a daemon that dies unplanned is restarted (like a kill with "
        "end = now + restart_delay); false: its death ends the run, naming it")
    restart_delay: float = Field(
        5.0, ge=0, le=600, description="restart_on_death: the restart comes this long after "
        "the death [s, mission time]")
    modem: Literal["simulated", "evologics"] = Field(
        "simulated", description="the vehicles' acoustic modems in `medusa-sitl run`: the "
        "simulated modem, or an emulated EvoLogics S2C per vehicle (AT commands over TCP)")
    evologics: EvologicsSection = EvologicsSection()


def daemon_link_timeout(s: SitlSection) -> float:
    """The link timeout [s, wall] the orchestrator gives the daemons: the world's longest
    wait for one vehicle (an answer or a restarted daemon's first answer) plus the
    watchdog plus 10 s, so that a daemon never gives up on the world before the world or
    the orchestrator has named the culprit and stopped the run."""
    return max(s.answer_timeout, s.startup_timeout) + s.watchdog_timeout + 10.0


class Mission(Model):
    name: str = Field(min_length=1)
    seed: int = Field(1, ge=0)
    duration: float = Field(1200.0, gt=0, description="upper bound on simulated time [s]")
    settle_time: float = Field(60.0, ge=0, description="metrics start after this [s]")
    dt: float = Field(0.01, gt=0, le=0.05, description="physics step [s]")
    path: PathConfig
    formation: FormationSpec = FormationSpec()
    follower: FollowerSection = FollowerSection()
    leaders: LeadersSection = LeadersSection()
    ranging: RangingPlan = RangingPlan()
    fleet: FleetSection = FleetSection()
    channel: ChannelConfig = ChannelConfig()
    current: Current = Current()
    sensors: Sensors = Sensors()
    radio: Radio = Radio()
    vehicle: VehicleModel = VehicleModel()
    transducers: Transducers = Transducers()
    criteria: Criteria = Criteria()
    faults: list[Fault] = Field(default_factory=list, description="[[faults]] (sitl.faults)")
    sitl: SitlSection = SitlSection()

    @model_validator(mode="after")
    def _consistent(self) -> Mission:
        if self.settle_time >= self.duration:
            raise ValueError("settle_time must be shorter than duration")
        steps = 1.0 / (self.sensors.rate * self.dt)
        if abs(steps - round(steps)) > 1e-9:
            raise ValueError("1/sensors.rate must be a whole number of physics steps dt")
        need = self.shortest_turnaround(PING_FRAME_BYTES)
        if self.ranging.turnaround < need:
            raise ValueError(
                f"ranging.turnaround = {self.ranging.turnaround} s is shorter than ping airtime "
                f"+ processing latency + one control period = {need:.3f} s: every reply "
                "would start late"
            )
        self._scheme_fits()
        return self

    def airtime(self, n_bytes: int) -> float:
        """Airtime [s] of a frame of ``n_bytes`` on the mission's channel."""
        return 8 * n_bytes / self.channel.bit_rate

    def _scheme_fits(self) -> None:
        """``broadcast`` and ``owtt``: the timing's airtimes are at least the frames' real
        ones on this channel (the reply spacing and the slots are computed from them),
        every reply delay at least the shortest turnaround (as tdma's), and (owtt) a
        leader frame fits its slot."""
        r = self.ranging
        if r.scheme == "tdma":
            return
        name = f"ranging.{r.scheme}"
        timing = (r.broadcast if r.scheme == "broadcast" else r.owtt).timing
        need_turn = self.shortest_turnaround(PING_FRAME_BYTES)
        checks = [("timing.ping_airtime", timing.ping_airtime, PING_FRAME_BYTES, "ping"),
                  ("timing.reply_airtime", timing.reply_airtime, REPLY_FRAME_BYTES, "reply")]
        if r.scheme == "owtt":
            checks.append(("frame_airtime", r.owtt.frame_airtime, LEADER_FRAME_BYTES,
                           "leader frame"))
        for key, value, n_bytes, what in checks:
            if value < self.airtime(n_bytes) - 1e-12:
                raise ValueError(
                    f"{name}.{key} = {value} s is shorter than the {what}'s airtime "
                    f"{self.airtime(n_bytes):.3f} s ({n_bytes} bytes at "
                    f"{self.channel.bit_rate:g} bit/s): the frame does not fit")
        for leader, delay in zip(timing.leaders, timing.delays, strict=True):
            if delay < need_turn:
                raise ValueError(
                    f"{name}.timing.delays: leader {leader}'s {delay} s is shorter than ping "
                    f"airtime + processing latency + one control period = {need_turn:.3f} s: "
                    "its replies would start late")

    def shortest_turnaround(self, ping_bytes: int) -> float:
        """Ping airtime + processing latency + one control period [s]: the shortest
        turnaround with which no reply starts late, for pings of ``ping_bytes``."""
        return (8 * ping_bytes / self.channel.bit_rate + self.channel.processing_latency
                + 1.0 / self.sensors.rate)


class LoadedMission:
    """A validated mission plus its onboard plan (the role cores' configurations)."""

    def __init__(self, mission: Mission, data: dict, file: str | Path) -> None:
        self.mission = mission
        self.file = Path(file)
        self.data = data  # the merged tables, as validated
        self.plan = plan_from_tables(data, file)
        self.follower = self.plan.follower
        self.leader = self.plan.leader
        need = mission.shortest_turnaround(PING_DEPTH_FRAME_BYTES)
        if self.follower.depth.dives and mission.ranging.turnaround < need:
            raise ConfigError(self.file, "ranging.turnaround", (
                f"{mission.ranging.turnaround} s is shorter than the airtime of a ping with "
                f"the depth byte + processing latency + one control period = {need:.3f} s "
                "(the follower dives): replies would start late"))
        for n, fault in enumerate(mission.faults):
            problem = target_problem(fault, self.plan.role_of)
            if problem is not None:
                raise ConfigError(self.file, f"faults.{n}.target", problem)

    def leader_offsets(self) -> tuple[float, float]:
        """Lateral offsets [m] of leaders 2 (port, -d/2) and 3 (starboard, +d/2)."""
        return self.plan.leader_offsets()

    def resolved_toml(self) -> str:
        """The mission as one TOML file: ``extends`` merged, overrides and seed written out.

        Loading the text gives back :attr:`data` exactly (checked here: floats are written
        with ``repr``, which round-trips), so a run folder's copy reproduces the run.
        """
        text = (f"# {self.mission.name}, seed {self.mission.seed}: the mission of {self.file}, "
                "its extends chain merged.\n"
                "# Reproduce the run: medusa-sitl simulate <this file> --out DIR\n"
                + to_toml(self.data))
        if tomllib.loads(text) != self.data:
            raise ValueError(f"{self.file}: the resolved mission does not round-trip as TOML")
        return text


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _toml_key(k: str) -> str:
    return k if _BARE_KEY.fullmatch(k) else json.dumps(k, ensure_ascii=False)


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a JSON string is a TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def to_toml(data: dict, prefix: str = "") -> str:
    """``data`` (the tables of a TOML file) as TOML text: scalars and arrays first, then one
    ``[table]`` per nested table (omitted when it holds only tables); tables inside arrays
    are inline. ``prefix`` is the dotted name of ``data`` in the file."""
    out = "".join(f"{_toml_key(k)} = {_toml_value(v)}\n" for k, v in data.items()
                  if not isinstance(v, dict))
    for k, v in data.items():
        if isinstance(v, dict):
            name = prefix + _toml_key(k)
            own = not v or any(not isinstance(x, dict) for x in v.values())
            out += (f"\n[{name}]\n" if own else "") + to_toml(v, name + ".")
    return out


def load_mission(
    path: str | Path, seed: int | None = None, overrides: dict | None = None
) -> LoadedMission:
    """Read, validate and (optionally) re-seed a mission file.

    ``overrides`` are merged into the file's tables before validation (sweeps, benchmarks).
    """
    data = read_with_extends(path)
    if overrides:
        data = deep_merge(data, overrides)
    if seed is not None:
        data["seed"] = seed
    return mission_from_tables(data, path)


def mission_from_tables(data: dict, file: str | Path) -> LoadedMission:
    """Validate the merged tables of a mission (``extends`` already resolved, as in
    :attr:`LoadedMission.data`); ``file`` is the mission file they came from, named in
    error messages and in :meth:`LoadedMission.resolved_toml`. A campaign worker rebuilds
    each run's mission this way, without needing the mission files."""
    return LoadedMission(validate(Mission, data, file), data, file)
