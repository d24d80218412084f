"""The role core of one daemon run, built from the vehicle config and the mission's plan.

:func:`load_run` is everything the daemon does before it opens a file or a link: it reads
and validates the vehicle config (:mod:`medusa_onboard.daemon.vehicle_config`) for the
selected profile, the mission's plan (:mod:`medusa_onboard.roles.plan`: d [m], speed
[m/s], centre path in local NED metres, ranging, core tuning) and the mission's
``[vehicle]`` table (the hull and thrusters the inner loops assume, as in the in-process
simulator), checks the vehicle config's ``sysid`` and ``role`` against the plan
(:func:`check_role`: ``Plan.role_of``), and builds the core: a follower of the plan's fleet a
:class:`~medusa_onboard.roles.follower.Follower` in its slot, a leader of
``ranging.leaders`` a :class:`~medusa_onboard.roles.leader.Leader` on its offset path (-d/2
the port one, +d/2 the starboard one). Every inconsistency is a
:class:`~medusa_onboard.common.config.ConfigError` naming the file, the key and the reason.

:func:`role_report` is the role's part of the daemon's stop event.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from medusa_onboard.acoustics.owtt_schedule import OwttFollower
from medusa_onboard.common.config import ConfigError, validate
from medusa_onboard.control.vehicle_model import VehicleModel
from medusa_onboard.daemon.vehicle_config import DaemonSettings, load_vehicle_config
from medusa_onboard.roles import follower_telemetry
from medusa_onboard.roles.follower import Follower
from medusa_onboard.roles.follower_ranging import SchemeRanging
from medusa_onboard.roles.leader import Leader
from medusa_onboard.roles.plan import Plan, load_plan, read_with_extends

Core = Follower | Leader

ESTIMATE_COLUMNS: list[str] = follower_telemetry.ESTIMATE_COLUMNS
"""Columns of the follower's ``estimates.csv`` (one row per tick; the simulator's too)."""
RANGE_COLUMNS: list[str] = follower_telemetry.RANGE_LOG_COLUMNS
"""Columns of the follower's ``ranges.csv`` (one row per range, accepted or not)."""


@dataclass(frozen=True)
class RunSetup:
    """What one run is: resolved settings, the mission's plan, the core built for them."""

    settings: DaemonSettings
    plan: Plan
    core: Core


def mission_vehicle_model(mission: Path) -> VehicleModel:
    """The mission's ``[vehicle]`` table (the simulator's hull and thrusters), or MEDUSA's
    defaults: the model the inner loops' feed-forward and thrust allocation assume."""
    data = read_with_extends(mission)
    return validate(VehicleModel, data.get("vehicle", {}), mission, "vehicle")


def check_role(settings: DaemonSettings, plan: Plan) -> None:
    """ConfigError naming the vehicle config file and its key unless the plan has
    ``settings.sysid`` with ``settings.role``."""
    try:
        role = plan.role_of(settings.sysid)
    except ValueError:
        raise ConfigError(settings.file, "sysid", (
            f"{settings.sysid} is not a vehicle of the mission {plan.file}: its followers "
            f"are {list(plan.follower_ids)} (fleet.followers), its leaders "
            f"{list(plan.leader_ids)} (ranging.leaders)")) from None
    if role != settings.role:
        raise ConfigError(settings.file, "role", (
            f"is {settings.role!r}, but sysid {settings.sysid} is a {role} in the mission "
            f"{plan.file} ({'fleet.followers' if role == 'follower' else 'ranging.leaders'})"))


def build_core(settings: DaemonSettings, plan: Plan, model: VehicleModel | None = None) -> Core:
    """The role core of ``settings.sysid`` for ``plan`` (ConfigError if they disagree)."""
    if settings.role == "follower":
        if settings.sysid not in plan.followers:
            raise ConfigError(plan.file, "fleet.followers",
                              f"are {list(plan.follower_ids)}: none is this vehicle's sysid "
                              f"{settings.sysid}")
        return Follower(plan.followers[settings.sysid], model, plan.centre_path(),
                        ping_lead=settings.modem.ping_lead)
    sysid = settings.sysid
    if sysid not in plan.follower.ranging.leaders:
        raise ConfigError(plan.file, "ranging.leaders",
                          f"does not include this leader's sysid {sysid}")
    neighbours = tuple(j for j in plan.leader_ids if j != sysid)
    return Leader(plan.leader, sysid, plan.centre_path(), plan.leader_offset(sysid),
                  plan.formation.speed, neighbours=neighbours, model=model)


def load_run(config: str | Path, profile: str, port_base: int | None = None,
             mission: str | Path | None = None, gcs_port: int | None = None,
             keys: str | Path | None = None) -> RunSetup:
    """Settings, plan and core of a run (arguments as :func:`load_vehicle_config`'s).
    Opens nothing but the key files; raises ConfigError."""
    settings = load_vehicle_config(config, profile, port_base, mission, gcs_port, keys)
    plan = load_plan(settings.mission)
    check_role(settings, plan)
    core = build_core(settings, plan, mission_vehicle_model(settings.mission))
    return RunSetup(settings, plan, core)


def plan_summary(plan: Plan) -> dict[str, Any]:
    """JSON-serialisable view of the plan, for the log's config event."""
    return {"file": str(plan.file), "formation": plan.formation.model_dump(),
            "fleet": {"followers": list(plan.follower_ids), "leaders": list(plan.leader_ids)},
            "follower": plan.follower.model_dump(), "leader": plan.leader.model_dump()}


def role_report(core: Core) -> dict[str, Any]:
    """The role's counters for the stop event: ``{"ranging": ...}`` (follower) or
    ``{"leader": ...}`` (pings answered, coordination broadcasts, neighbours' messages
    dropped as reordered, taken as restarts, refused as stamped too far ahead of or behind
    our own time, gamma [m], done)."""
    if isinstance(core, Follower):
        rs = core.ranging.stats
        out: dict[str, Any] = {"ranging": {
            "requested": rs.requested, "ok": rs.ok, "timeouts": rs.timeouts,
            "stale": rs.stale, "invalid": rs.invalid, "ranges_rejected": rejected_ranges(core),
            "out_of_order": core.out_of_order}}
        scheme = core.ranging.scheme if isinstance(core.ranging, SchemeRanging) else None
        if isinstance(scheme, OwttFollower):  # frames heard, invalid, before the clock was set
            out["owtt"] = {**asdict(scheme.stats), "common_offset": scheme.common_offset}
        return out
    return {"leader": {"pings_answered": core.responder.pings_answered,
                       "pings_ignored": core.responder.pings_ignored,
                       "broadcasts": core.coordinator.broadcasts,
                       "radio_dropped": core.coordinator.dropped,
                       "radio_restarts": core.coordinator.restarts,
                       "radio_future": core.coordinator.future,
                       "radio_stale": core.coordinator.stale,
                       "gamma": core.gamma, "done": core.done}}


def rejected_ranges(follower: Follower) -> int:
    """Ranges the follower's position estimator rejected so far (both leaders)."""
    return follower.estimate.rejected
