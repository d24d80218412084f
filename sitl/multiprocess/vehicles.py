"""The vehicles of a multi-process run: their ids, names and vehicle configs, from the plan.

No id is a constant here: the followers are the mission's ``[fleet]`` (the plan's
``follower_ids``; without ``[fleet]`` one follower, id 1), the leaders its
``ranging.leaders`` (:class:`~medusa_onboard.roles.plan.Plan`). Each vehicle gets one
daemon:

- name: ``follower`` for the only follower of a mission of one, else ``follower<id>``;
  ``leader<id>`` for a leader (the log files ``logs/NAME.*``, the failure messages);
- config (``--vehicles DIR``): ``DIR/NAME.toml`` when it is there with that sysid (the
  shipped ``follower.toml``, ``leader2.toml``, ``leader3.toml``: the paper's run is the one
  of before), else one generated into ``OUT/vehicles/NAME.toml`` from the role's template,
  ``DIR/follower.toml`` for a follower, ``DIR/leader.toml`` or else the first
  ``DIR/leader*.toml`` by name for a leader, with its ``sysid`` and ``name`` set and its
  relative paths (``mission``, ``[security]``) made absolute. Everything else (profiles,
  timeouts, GCS) is the template's; the run gives each daemon ``--mission``,
  ``--port-base``, ``--gcs-port`` and ``--keys``.

:func:`truth_columns` is the one place the run asks the world for its truth table's
columns.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from medusa_onboard.common.config import ConfigError, read_toml
from sitl.mission import LoadedMission, to_toml
from sitl.results.outputs import OutputError, write_text
from sitl.world import truth_columns as world_truth_columns

FOLLOWER_TEMPLATE = "follower.toml"
LEADER_TEMPLATE = "leader.toml"
GENERATED_DIR = "vehicles"
"""The run folder's generated vehicle configs."""


def follower_ids(lm: LoadedMission) -> tuple[int, ...]:
    """The followers' system ids, in the fleet's order."""
    return lm.plan.follower_ids


def leader_ids(lm: LoadedMission) -> tuple[int, ...]:
    """The leaders' system ids: port, starboard."""
    return lm.plan.leader_ids


def vehicle_ids(lm: LoadedMission) -> tuple[int, ...]:
    """Every vehicle of the run: the followers, then the leaders."""
    return lm.plan.vehicle_ids


def truth_columns(lm: LoadedMission) -> list[str]:
    """The columns of the world's ``truth.csv`` for the mission's vehicles
    (:func:`sitl.world.truth_columns` of its followers and leaders)."""
    return world_truth_columns(follower_ids(lm), leader_ids(lm))


@dataclass(frozen=True)
class RunVehicle:
    """One vehicle of a run: its daemon's name, id, role, and where its config comes from
    (``generated``: written from the template by :func:`write_configs`)."""

    name: str
    sysid: int
    role: str
    template: Path
    generated: bool

    def config(self, out: Path) -> Path:
        """The config file the daemon reads."""
        return out / GENERATED_DIR / f"{self.name}.toml" if self.generated else self.template


def _sysid_of(path: Path) -> int | None:
    try:
        sysid = read_toml(path).get("sysid")
    except (ConfigError, OSError):
        return None
    return sysid if isinstance(sysid, int) else None


def _template(vehicles_dir: Path, role: str) -> Path:
    """The role's template in ``vehicles_dir``; ValueError naming what is missing."""
    if role == "follower":
        path = vehicles_dir / FOLLOWER_TEMPLATE
    else:
        path = vehicles_dir / LEADER_TEMPLATE
        if not path.is_file():
            path = next(iter(sorted(vehicles_dir.glob("leader*.toml"))), path)
    if not path.is_file():
        raise ValueError(f"{path}: vehicle config not found")
    return path


def run_vehicles(lm: LoadedMission, vehicles_dir: Path) -> list[RunVehicle]:
    """Every vehicle of the mission with its config (see the module docstring), followers
    first; ValueError naming a template that is missing. Reads only."""
    followers = follower_ids(lm)
    out = []
    for sysid in vehicle_ids(lm):
        role = lm.plan.role_of(sysid)
        if role == "follower":
            name = "follower" if len(followers) == 1 else f"follower{sysid}"
        else:
            name = f"leader{sysid}"
        own = vehicles_dir / f"{name}.toml"
        if own.is_file() and _sysid_of(own) == sysid:
            out.append(RunVehicle(name, sysid, role, own, generated=False))
        else:
            out.append(RunVehicle(name, sysid, role, _template(vehicles_dir, role), True))
    return out


def write_configs(vehicles: list[RunVehicle], out: Path) -> None:
    """Write the generated configs of ``vehicles`` into ``OUT/vehicles/`` (OutputError)."""
    for v in vehicles:
        if not v.generated:
            continue
        data = read_toml(v.template)
        here = v.template.parent.resolve()
        data.update(sysid=v.sysid, name=v.name)
        if isinstance(data.get("mission"), str):
            data["mission"] = str(here / data["mission"])
        security = data.get("security")
        if isinstance(security, dict):
            for key in ("command_key", "fleet_key", "state_dir"):
                if isinstance(security.get(key), str):
                    security[key] = str(here / security[key])
        path = v.config(out)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OutputError(path.parent, e.strerror or str(e)) from None
        write_text(path, f"# generated by medusa-sitl run from {v.template}\n"
                   + to_toml(data))
