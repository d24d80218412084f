"""The formation plan: the part of a mission file the onboard software needs.

A mission TOML (``configs/missions/``) describes a whole run; every vehicle needs only its
plan: the formation (d, speed), the centre path, the ranging protocol and the overrides of
the role cores' tuning (``[follower.core]``, ``[leaders.core]``). Both the simulator and
the daemon derive the cores' configurations here, so a value has one place.
``extends = "other.toml"`` takes another file's tables and changes only what is written.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from medusa_onboard.acoustics.ranging import RangingConfig
from medusa_onboard.common.config import ConfigError, Model, read_toml, validate
from medusa_onboard.control.depth_checks import check_depth_plan
from medusa_onboard.control.vehicle_model import VehicleModel
from medusa_onboard.guidance.paths import Path as CentrePath
from medusa_onboard.guidance.paths import PathConfig, path_from_config
from medusa_onboard.roles.follower_config import FollowerConfig
from medusa_onboard.roles.leader import LeaderCoreConfig

FOLLOWER = 1
LEADERS = (2, 3)  # 2 = port (-d/2), 3 = starboard (+d/2)


class FormationSpec(Model):
    d: float = Field(13.0, gt=0, description="side of the triangle [m]")
    speed: float = Field(0.5, gt=0, le=1.5, description="formation speed v_f [m/s]")


class Transducers(Model):
    """Where the acoustic transducers sit (``[transducers]``): what turns a slant range
    into the horizontal. Defaults: all in one plane (the paper's surface missions)."""

    leaders: float = Field(
        0.0, ge=0, le=10, description="depth of the leaders' transducers [m] (a surface "
        "vehicle's hull-mounted modem: about 0.3-1 m)")
    follower: float = Field(
        0.0, ge=-2, le=2, description="the follower's transducer below its pressure sensor "
        "[m] (negative: above it)")


class _CoreSection(Model):
    core: dict = Field(default_factory=dict, description="role core overrides")


class PlanTables(Model):
    """The onboard tables of a mission file, validated; other tables are not looked at."""

    path: PathConfig
    formation: FormationSpec = FormationSpec()
    ranging: RangingConfig = RangingConfig()
    follower: _CoreSection = _CoreSection()
    leaders: _CoreSection = _CoreSection()
    transducers: Transducers = Transducers()
    vehicle: VehicleModel = VehicleModel()


def deep_merge(base: dict, extra: dict) -> dict:
    """``base`` with the tables of ``extra`` merged in recursively (``extra`` wins)."""
    out = dict(base)
    for k, v in extra.items():
        both_tables = isinstance(v, dict) and isinstance(out.get(k), dict)
        out[k] = deep_merge(out[k], v) if both_tables else v
    return out


def read_with_extends(path: str | Path, depth: int = 0) -> dict:
    """A file's tables with ``extends`` (relative to the file) merged under them."""
    path = Path(path)
    data = read_toml(path)
    base = data.pop("extends", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ConfigError(path, "extends", "must be a file name (string)")
    if depth > 4:
        raise ConfigError(path, "extends", "chain is too deep (a loop?)")
    return deep_merge(read_with_extends(path.parent / base, depth + 1), data)


def _with(section: dict, base: dict, file: Path, key: str) -> dict:
    """Core overrides plus the values the plan owns (which the overrides may not set)."""
    merged = dict(section)
    for k, v in base.items():
        if k in merged:
            raise ConfigError(file, f"{key}.{k}", "is set by the mission, not per vehicle")
        merged[k] = v
    return merged


class Plan:
    """Validated plan and the role cores' configurations derived from it."""

    def __init__(self, tables: PlanTables, file: str | Path) -> None:
        self.tables = tables
        self.file = Path(file)
        ranging = tables.ranging.model_dump()
        self.leader = validate(
            LeaderCoreConfig,
            _with(tables.leaders.core, {"ranging": ranging}, self.file, "leaders.core"),
            self.file, "leaders.core",
        )
        core = dict(tables.follower.core)
        core["depth"] = _with(core.get("depth", {}), {
            "leader_transducer_depth": tables.transducers.leaders,
            "transducer_offset": tables.transducers.follower,
        }, self.file, "follower.core.depth")
        self.follower = validate(
            FollowerConfig,
            _with(core, {
                "d": tables.formation.d, "ranging": ranging,
                "speed_prior": tables.formation.speed,
                "leaders_pause_after": (self.leader.pause_after_lost
                                        if self.leader.pause_when_follower_lost else None),
                "leaders_pause_after_degraded": (
                    self.leader.pause_after_degraded
                    if self.leader.pause_when_follower_lost else None),
            }, self.file, "follower.core"),
            self.file, "follower.core",
        )
        self._check_depth()
        centre = self.centre_path()
        for lateral in self.leader_offsets():  # each leader's path must exist
            try:
                centre.offset(lateral)
            except ValueError as e:
                raise ConfigError(self.file, "path", f"with formation.d = {tables.formation.d} "
                                  f"m: {e}") from None

    def _check_depth(self) -> None:
        """The follower's depth plan against the vehicle, the limits and the triangle
        (:func:`~medusa_onboard.control.depth_checks.check_depth_plan`), before any work."""
        depth = self.follower.depth
        if not depth.dives:
            return
        problems = check_depth_plan(depth.plan_config, self.tables.vehicle,
                                    self.tables.formation.d, depth.leader_transducer_depth,
                                    depth.limits, depth.control)
        if problems:
            key, reason = problems[0]
            more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
            raise ConfigError(self.file, key, reason + more)

    @property
    def formation(self) -> FormationSpec:
        return self.tables.formation

    def centre_path(self) -> CentrePath:
        return path_from_config(self.tables.path)

    def leader_offset(self, sysid: int) -> float:
        """Lateral offset [m] of a leader's path: -d/2 for 2 (port), +d/2 for 3."""
        half = 0.5 * self.tables.formation.d
        return {LEADERS[0]: -half, LEADERS[1]: half}[sysid]

    def leader_offsets(self) -> tuple[float, float]:
        return tuple(self.leader_offset(i) for i in LEADERS)


def plan_from_tables(data: dict, file: str | Path) -> Plan:
    picked = {k: data[k] for k in ("path", "formation", "ranging", "transducers", "vehicle")
              if k in data}
    for role in ("follower", "leaders"):
        if isinstance(data.get(role), dict) and "core" in data[role]:
            picked[role] = {"core": data[role]["core"]}
    return Plan(validate(PlanTables, picked, file), file)


def load_plan(path: str | Path) -> Plan:
    """The plan of a mission file (for the daemon)."""
    return plan_from_tables(read_with_extends(path), path)
