"""The formation plan: the part of a mission file the onboard software needs.

A mission TOML (``configs/missions/``) describes a whole run; every vehicle needs only its
plan: the formation (d, speed), the centre path, the ranging protocol and the overrides of
the role cores' tuning (``[follower.core]``, ``[leaders.core]``). Both the simulator and
the daemon derive the cores' configurations here, so a value has one place.
``extends = "other.toml"`` takes another file's tables and changes only what is written.

The fleet (``[fleet]``, :class:`FleetSpec`): the leaders are ``ranging.leaders`` (port
first, then starboard: their paths are offset -d/2 and +d/2 from the centre path); the
followers are ``[[fleet.followers]]``, each with its system id, its slot
(:mod:`~medusa_onboard.guidance.slots`; none: the paper's triangle) and its core overrides
merged over ``[follower.core]`` (its own depth plan, for instance). Without ``[fleet]`` the
mission has one follower, id 1, in the paper's slot: every mission of before. No system id
is a constant in code: every layer asks the plan (:attr:`Plan.follower_ids`,
:attr:`Plan.leader_ids`, :meth:`Plan.role_of`).
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from medusa_onboard.acoustics.scheme_config import RangingPlan
from medusa_onboard.acoustics.scheme_gaps import (
    GAP_MARGIN,
    MAX_LEADER_PERIOD,
    leader_period,
    range_gap,
    report_gap,
)
from medusa_onboard.common.config import ConfigError, Model, read_toml, validate
from medusa_onboard.control.depth_checks import check_depth_plan
from medusa_onboard.control.vehicle_model import VehicleModel
from medusa_onboard.guidance.paths import Path as CentrePath
from medusa_onboard.guidance.paths import PathConfig, path_from_config
from medusa_onboard.guidance.slots import Slot, SlotBounds, SlotSpec, paper_slot, slot_problems
from medusa_onboard.roles.follower_config import FollowerConfig
from medusa_onboard.roles.leader import LeaderCoreConfig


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


class FleetFollower(Model):
    """The onboard part of a ``[[fleet.followers]]`` entry (a mission's entry may hold
    the simulator's keys too: the plan reads only these)."""

    id: int = Field(ge=1, le=255, description="the follower's MAVLink system id")
    slot: SlotSpec | None = Field(None, description="its place in the formation frame; "
                                  "none: the paper's triangle (both ranges d)")
    core: dict = Field(default_factory=dict, description="FollowerConfig overrides, merged "
                       "over [follower.core]")


class FleetSpec(Model):
    """``[fleet]``: the followers behind the two leaders (``ranging.leaders``)."""

    followers: tuple[FleetFollower, ...] = Field(
        (FleetFollower(id=1),), min_length=1, description="the followers, in the channel's "
        "order (tdma and broadcast slots, owtt status slots)")
    bounds: SlotBounds = Field(default_factory=SlotBounds, description="what the slots "
                               "must keep (guidance.slots)")


class PlanTables(Model):
    """The onboard tables of a mission file, validated; other tables are not looked at."""

    path: PathConfig
    formation: FormationSpec = FormationSpec()
    ranging: RangingPlan = RangingPlan()
    fleet: FleetSpec = FleetSpec()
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
        fleet = tables.fleet
        ids = tuple(f.id for f in fleet.followers)
        self._check_ids(ids)
        self.ranging = tables.ranging.with_followers(ids)
        ranging = self.ranging.model_dump()
        self.leader = validate(
            LeaderCoreConfig,
            _with(tables.leaders.core, {"ranging": ranging, "followers": ids}, self.file,
                  "leaders.core"),
            self.file, "leaders.core",
        )
        self.slots: dict[int, Slot] = {}
        self.followers: dict[int, FollowerConfig] = {}
        for n, entry in enumerate(fleet.followers):
            self.slots[entry.id] = self._slot(n, entry)
            self.followers[entry.id] = self._follower_config(n, entry, ids, ranging)
        self._check_slots()
        self._check_timers()
        for n, cfg in enumerate(self.followers.values()):
            self._check_depth(cfg, n)
        centre = self.centre_path()
        for lateral in self.leader_offsets():  # each leader's path must exist
            try:
                centre.offset(lateral)
            except ValueError as e:
                raise ConfigError(self.file, "path", f"with formation.d = {tables.formation.d} "
                                  f"m: {e}") from None

    # -- the fleet ------------------------------------------------------------------------
    @property
    def follower_ids(self) -> tuple[int, ...]:
        """The followers' system ids, in the channel's order."""
        return tuple(self.followers)

    @property
    def leader_ids(self) -> tuple[int, int]:
        """The leaders' system ids: port, starboard (``ranging.leaders``)."""
        a, b = self.tables.ranging.leaders
        return a, b

    @property
    def vehicle_ids(self) -> tuple[int, ...]:
        """Every vehicle: the followers, then the leaders."""
        return (*self.follower_ids, *self.leader_ids)

    @property
    def follower(self) -> FollowerConfig:
        """The first follower's configuration (the only one of a mission without a fleet)."""
        return next(iter(self.followers.values()))

    def role_of(self, sysid: int) -> str:
        """``"follower"`` or ``"leader"``; ValueError for an id the plan does not have."""
        if sysid in self.followers:
            return "follower"
        if sysid in self.leader_ids:
            return "leader"
        raise ValueError(f"system id {sysid} is none of the plan's followers "
                         f"{self.follower_ids} or leaders {self.leader_ids}")

    def _check_ids(self, ids: tuple[int, ...]) -> None:
        leaders = self.tables.ranging.leaders
        if len(leaders) != 2 or leaders[0] == leaders[1]:
            raise ConfigError(self.file, "ranging.leaders", f"{list(leaders)}: a formation "
                              "needs two distinct leaders (port, starboard)")
        if len(set(ids)) != len(ids):
            raise ConfigError(self.file, "fleet.followers", f"ids {list(ids)} repeat one")
        both = sorted(set(ids) & set(leaders))
        if both:
            raise ConfigError(self.file, "fleet.followers", f"id {both[0]} is a leader "
                              "(ranging.leaders)")
        scheme = self.tables.ranging
        if scheme.scheme != "tdma":
            base = (scheme.broadcast if scheme.scheme == "broadcast" else scheme.owtt).timing
            if base.baseline < self.tables.formation.d:
                raise ConfigError(self.file, f"ranging.{scheme.scheme}.timing.baseline",
                                  f"{base.baseline} m is shorter than formation.d = "
                                  f"{self.tables.formation.d} m: the replies' spacing assumes "
                                  "the leaders at most that far apart")

    def _slot(self, n: int, entry: FleetFollower) -> Slot:
        d = self.tables.formation.d
        if entry.slot is None:
            return paper_slot(d)
        try:
            return entry.slot.to_slot(d)
        except ValueError as e:
            raise ConfigError(self.file, f"fleet.followers[{n}].slot", str(e)) from None

    def _check_slots(self) -> None:
        """The slots against :class:`SlotBounds` (behind, off the baseline, apart), before
        any work."""
        problems = slot_problems(list(self.slots.values()), self.tables.fleet.bounds)
        if problems:
            more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
            raise ConfigError(self.file, "fleet.followers", problems[0] + more)

    def _check_timers(self) -> None:
        """The scheme's period per leader (at most :data:`MAX_LEADER_PERIOD`) and the modes'
        timers against its gaps with K followers
        (:mod:`~medusa_onboard.acoustics.scheme_gaps`), before any work: a follower's
        ``lost_after`` and the leaders' ``follower_silent_after`` (when they pause for a
        follower) at least :data:`GAP_MARGIN` gaps, else a follower is lost (or taken for
        silent) between two ranges of a loss-free channel."""
        ranging, k = self.ranging, len(self.followers)
        scheme = f"ranging.scheme = {ranging.scheme!r} with {k} follower(s)"
        period = leader_period(ranging, k)
        if period > MAX_LEADER_PERIOD:
            raise ConfigError(self.file, "ranging.scheme", f"{scheme} gives each follower a "
                              f"range of each leader every {period:g} s, over the "
                              f"{MAX_LEADER_PERIOD:g} s a fleet has flown without colliding "
                              "(docs/fleet.md): fewer followers or a scheme whose "
                              "period does not grow with K (owtt)")
        gap = range_gap(ranging, k)
        for n, (i, cfg) in enumerate(self.followers.items()):
            if cfg.modes.lost_after < GAP_MARGIN * gap:
                key = (f"fleet.followers[{n}].core.modes.lost_after"
                       if "modes" in self.tables.fleet.followers[n].core
                       else "follower.core.modes.lost_after")
                raise ConfigError(self.file, key, f"{cfg.modes.lost_after} s (follower {i}) "
                                  f"is under {GAP_MARGIN} x the {gap:g} s between two ranges "
                                  f"of {scheme}: at least {GAP_MARGIN * gap:g} s, or a "
                                  "scheme with a shorter gap")
        report = report_gap(ranging, k)
        silent = self.leader.follower_silent_after
        if self.leader.pause_when_follower_lost and silent < GAP_MARGIN * report:
            raise ConfigError(self.file, "leaders.core.follower_silent_after",
                              f"{silent} s is under {GAP_MARGIN} x the {report:g} s between "
                              f"two transmissions of a follower with {scheme}: at least "
                              f"{GAP_MARGIN * report:g} s")

    def _follower_config(self, n: int, entry: FleetFollower, ids: tuple[int, ...],
                         ranging: dict) -> FollowerConfig:
        tables = self.tables
        key = f"fleet.followers[{n}].core" if entry.core else "follower.core"
        core = deep_merge(tables.follower.core, entry.core)
        core["depth"] = _with(core.get("depth", {}), {
            "leader_transducer_depth": tables.transducers.leaders,
            "transducer_offset": tables.transducers.follower,
        }, self.file, f"{key}.depth")
        slot = self.slots[entry.id]
        return validate(
            FollowerConfig,
            _with(core, {
                "sysid": entry.id, "followers": ids,
                "slot": None if entry.slot is None else (slot.r2, slot.r3),
                "d": tables.formation.d, "ranging": ranging,
                "speed_prior": tables.formation.speed,
                "leaders_pause_after": (self.leader.pause_after_lost
                                        if self.leader.pause_when_follower_lost else None),
                "leaders_pause_after_degraded": (
                    self.leader.pause_after_degraded
                    if self.leader.pause_when_follower_lost else None),
            }, self.file, key),
            self.file, key,
        )

    def _check_depth(self, cfg: FollowerConfig, n: int) -> None:
        """A follower's depth plan against the vehicle, the limits and the triangle
        (:func:`~medusa_onboard.control.depth_checks.check_depth_plan`), before any work."""
        depth = cfg.depth
        if not depth.dives:
            return
        problems = check_depth_plan(depth.plan_config, self.tables.vehicle,
                                    self.tables.formation.d, depth.leader_transducer_depth,
                                    depth.limits, depth.control)
        if problems:
            key, reason = problems[0]
            if len(self.followers) > 1:
                reason = f"follower {cfg.sysid} (fleet.followers[{n}]): {reason}"
            more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
            raise ConfigError(self.file, key, reason + more)

    @property
    def formation(self) -> FormationSpec:
        return self.tables.formation

    def centre_path(self) -> CentrePath:
        return path_from_config(self.tables.path)

    def leader_offset(self, sysid: int) -> float:
        """Lateral offset [m] of a leader's path: -d/2 for the port one, +d/2 starboard."""
        half = 0.5 * self.tables.formation.d
        port, stbd = self.leader_ids
        if sysid not in (port, stbd):
            raise ValueError(f"{sysid} is not a leader of {self.leader_ids}")
        return -half if sysid == port else half

    def leader_offsets(self) -> tuple[float, float]:
        return tuple(self.leader_offset(i) for i in self.leader_ids)


def plan_from_tables(data: dict, file: str | Path) -> Plan:
    picked = {k: data[k] for k in ("path", "formation", "ranging", "transducers", "vehicle")
              if k in data}
    fleet = data.get("fleet")
    if isinstance(fleet, dict):
        picked["fleet"] = _onboard_fleet(fleet)
    for role in ("follower", "leaders"):
        if isinstance(data.get(role), dict) and "core" in data[role]:
            picked[role] = {"core": data[role]["core"]}
    return Plan(validate(PlanTables, picked, file), file)


_FLEET_FOLLOWER_KEYS = tuple(FleetFollower.model_fields)


def _onboard_fleet(fleet: dict) -> dict:
    """The keys of ``[fleet]`` the plan reads (a mission's entries hold the simulator's
    too; :class:`sitl.mission.Mission` validates those)."""
    out = {k: v for k, v in fleet.items() if k in ("followers", "bounds")}
    if isinstance(out.get("followers"), list):
        out["followers"] = [
            {k: v for k, v in f.items() if k in _FLEET_FOLLOWER_KEYS} if isinstance(f, dict)
            else f for f in out["followers"]]
    return out


def load_plan(path: str | Path) -> Plan:
    """The plan of a mission file (for the daemon)."""
    return plan_from_tables(read_with_extends(path), path)
