"""The tuning a ground station may read and set (the MAVLink parameter protocol's table).

:data:`PARAMS` is the one place: each parameter's id (at most 16 characters), the dotted
key of the role core's config it is (``FollowerConfig`` or ``LeaderCoreConfig``), and the
roles that have it. Units, type and bounds are not repeated here: they are the pydantic
``Field`` of that key (:func:`bounds`, :func:`describe`), so a set is checked exactly as a
mission file is. :func:`set_param` validates a new value (bounds, the models' own
validators, e.g. ``ki < sqrt(3)/8 ksp``), hands the new frozen config to the core
(``set_config``: in force from the next tick) and answers with the value in force (the old
one when refused) and the reason. Every value is a MAVLink REAL32; it is stored rounded to
float32, so what a ground station reads back is exactly what the core uses.

An infinity is refused by the models themselves (``common.config.Model``: no non-finite
float except where the default is inf, "never", e.g. ``MODE_ABORT_AFT``). ``FORM_D`` is the
formation side d [m], the same as the command MAV_CMD_MEDUSA_SET_FORMATION_SIDE
(``Follower.set_d`` / ``Leader.set_d``); both go through :func:`d_problem` first: finite,
> 0, below the follower's ``ranging.max_range`` (a longer side makes every range invalid),
and the centre path must be offset by +-d/2 (no turn tighter than d/2; the leaders' own
rule). ``SYSID_THISMAV`` and ``FORM_SPEED`` (the plan's formation speed [m/s]) are read-only.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any, get_args

from pydantic import BaseModel
from pydantic.fields import FieldInfo

from medusa_onboard.common.config import ConfigError, with_value
from medusa_onboard.guidance.paths import Path as CentrePath
from medusa_onboard.roles.follower import Follower
from medusa_onboard.roles.follower_config import FollowerConfig
from medusa_onboard.roles.leader import Leader, LeaderCoreConfig

ID_LEN = 16  # PARAM_VALUE.param_id
F, L = "follower", "leader"
BOTH = frozenset({F, L})


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: ``id``, the dotted ``key`` in the role's core config, its ``roles``;
    ``read_only`` ones have no key (their value comes from the plan)."""

    id: str
    key: str
    roles: frozenset[str]
    read_only: bool = False


def _p(pid: str, key: str, roles: frozenset[str] | str) -> ParamSpec:
    return ParamSpec(pid, key, frozenset({roles}) if isinstance(roles, str) else roles)


PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("SYSID_THISMAV", "", BOTH, read_only=True),
    ParamSpec("FORM_SPEED", "", BOTH, read_only=True),
    _p("FORM_D", "d", BOTH),
    # the follower's formation law
    _p("FORM_KSP", "formation.ksp", F),
    _p("FORM_KI", "formation.ki", F),
    _p("FORM_KHP", "formation.khp", F),
    _p("FORM_VMAX", "formation.v_max", F),
    # the follower's joint estimator
    _p("EST_RNG_SD", "joint.range_sigma", F),
    _p("EST_POS_NOISE", "joint.position_noise", F),
    _p("EST_BIAS_NOISE", "joint.bias_noise", F),
    _p("EST_TURN_NOISE", "joint.turn_rate_noise", F),
    _p("EST_GATE_SD", "joint.gate_sigmas", F),
    # inner loops (both roles)
    _p("IL_SURGE_KP", "inner_loops.surge_kp", BOTH),
    _p("IL_SURGE_KI", "inner_loops.surge_ki", BOTH),
    _p("IL_YAW_KP", "inner_loops.yaw_kp", BOTH),
    _p("IL_YAW_KI", "inner_loops.yaw_ki", BOTH),
    _p("IL_YAW_KD", "inner_loops.yaw_kd", BOTH),
    # the follower's modes
    _p("MODE_DEGR_AFT", "modes.degraded_after", F),
    _p("MODE_LOST_AFT", "modes.lost_after", F),
    _p("MODE_LOST_SD", "modes.lost_sigma", F),
    _p("MODE_LOST_HOLD", "modes.lost_hold_max", F),
    _p("MODE_REACQ_AFT", "modes.reacquire_after", F),
    _p("MODE_ABORT_AFT", "modes.abort_after_lost", F),
    _p("MODE_INF_TOL", "modes.in_formation_tol", F),
    _p("MODE_INF_HOLD", "modes.in_formation_hold", F),
    _p("MODE_LEAVE_TOL", "modes.leave_formation_tol", F),
    # the leaders: path following, coordination, their modes
    _p("LDR_UMAX", "u_max", L),
    _p("PF_LOOKAHEAD", "path_following.lookahead", L),
    _p("PF_KI", "path_following.integral_gain", L),
    _p("CO_K", "coordination.k", L),
    _p("CO_C0", "coordination.c0", L),
    _p("MODE_PAUSE_AFT", "pause_after_lost", L),
    _p("MODE_SILENT_AFT", "follower_silent_after", L),
)

_BY_ID = {p.id: p for p in PARAMS}
assert len(_BY_ID) == len(PARAMS) and all(1 <= len(p.id) <= ID_LEN for p in PARAMS)

Core = Follower | Leader


def role_of(core: Core) -> str:
    return F if isinstance(core, Follower) else L


def config_model(role: str) -> type[BaseModel]:
    return FollowerConfig if role == F else LeaderCoreConfig


def params_for(core: Core) -> list[ParamSpec]:
    """The parameters of ``core``'s role, in table order (the protocol's indices)."""
    role = role_of(core)
    return [p for p in PARAMS if role in p.roles]


def field_info(role: str, key: str) -> FieldInfo:
    """The pydantic field of the dotted ``key`` in the role's core config (``d``: the
    follower's, whose bounds the leaders' set_d keeps too)."""
    model: Any = config_model(F if key == "d" else role)
    *parents, name = key.split(".")
    for p in parents:
        ann = model.model_fields[p].annotation
        model = next(a for a in (ann, *get_args(ann)) if isinstance(a, type)
                     and issubclass(a, BaseModel))
    return model.model_fields[name]


def bounds(role: str, key: str) -> tuple[float, float, bool, bool]:
    """(lower, upper, lower inclusive, upper inclusive) of a key's Field constraints;
    -inf / inf where it has none. The models' own validators may refuse more."""
    lo, hi, lo_in, hi_in = -math.inf, math.inf, False, False
    for m in field_info(role, key).metadata:
        for attr, inclusive, is_lo in (("gt", False, True), ("ge", True, True),
                                       ("lt", False, False), ("le", True, False)):
            v = getattr(m, attr, None)
            if v is None:
                continue
            if is_lo:
                lo, lo_in = float(v), inclusive
            else:
                hi, hi_in = float(v), inclusive
    return lo, hi, lo_in, hi_in


def _interval(lo: float, hi: float, lo_in: bool, hi_in: bool) -> str:
    return f"{'[' if lo_in else '('}{lo:g}, {hi:g}{']' if hi_in else ')'}"


def d_problem(core: Core, d: float, centre: CentrePath | None = None) -> str | None:
    """Why ``d`` [m] cannot be the formation side (None: it may; the Field's bounds are
    checked after this): see the module docstring.
    ``centre``: the plan's centre path (None: not checked here)."""
    if not (math.isfinite(d) and d > 0.0):
        return f"d = {d:g}: must be a finite number > 0 m"
    if isinstance(core, Follower) and d >= core.cfg.ranging.max_range:
        return f"d = {d:g} m: not below ranging.max_range {core.cfg.ranging.max_range:g} m"
    if centre is not None:
        try:
            for side in (-0.5, 0.5):
                centre.offset(side * d)
        except ValueError:
            return f"d = {d:g} m: a turn of the path is tighter than d/2"
    return None


def describe(spec: ParamSpec, role: str) -> str:
    """The Field's description (units in brackets), for the table of docs/ground-station.md."""
    if spec.read_only:
        return {"SYSID_THISMAV": "MAVLink system id (read-only)",
                "FORM_SPEED": "the plan's formation speed [m/s] (read-only)"}[spec.id]
    return field_info(role, spec.key).description or ""


def float32(v: float) -> float:
    """``v`` rounded to the nearest float32 (what a REAL32 parameter carries); beyond the
    float32 range, an infinity of its sign."""
    try:
        return struct.unpack("<f", struct.pack("<f", v))[0]
    except OverflowError:
        return math.copysign(math.inf, v)


def _get(cfg: BaseModel, key: str) -> float:
    obj: Any = cfg
    for part in key.split("."):
        obj = getattr(obj, part)
    return float(obj)


def param_value(core: Core, spec: ParamSpec, plan_speed: float) -> float:
    """The value in force of ``spec`` on ``core``; ``plan_speed`` [m/s] is FORM_SPEED."""
    if spec.id == "SYSID_THISMAV":
        return float(core.cfg.sysid if isinstance(core, Follower) else core.sysid)
    if spec.id == "FORM_SPEED":
        return float32(plan_speed)
    if spec.id == "FORM_D" and isinstance(core, Leader):
        return float32(core.d)
    return float32(_get(core.cfg, spec.key))


@dataclass(frozen=True)
class ParamResult:
    """The answer to a set: accepted or not, the value in force afterwards, why
    (``read_only``: refused because the parameter cannot be set at all)."""

    accepted: bool
    value: float
    reason: str
    read_only: bool = False


def find(pid: str) -> ParamSpec | None:
    return _BY_ID.get(pid)


def set_param(core: Core, spec: ParamSpec, value: float, plan_speed: float,
              centre: CentrePath | None = None) -> ParamResult:
    """Set ``spec`` on ``core`` to ``value`` (see the module docstring; ``centre``: the
    plan's centre path, for FORM_D); never raises."""
    role = role_of(core)
    if role not in spec.roles:
        return ParamResult(False, math.nan, f"{spec.id}: not a {role} parameter")
    old = param_value(core, spec, plan_speed)
    if spec.read_only:
        return ParamResult(False, old, f"{spec.id} is read-only", read_only=True)
    if math.isnan(value):
        return ParamResult(False, old, f"{spec.id}: not a number")
    v = float32(value)
    why = d_problem(core, v, centre) if spec.id == "FORM_D" else None
    if why is not None:
        return ParamResult(False, old, why)
    if spec.id == "FORM_D":
        res = core.set_d(v)
        now = param_value(core, spec, plan_speed)
        return ParamResult(res.accepted, now, f"{spec.id} = {now:g}" if res.accepted
                           else f"{spec.id}: {res.reason}")
    try:
        cfg = with_value(core.cfg, spec.key, v, source=spec.id)
    except ConfigError as e:
        rng = _interval(*bounds(role, spec.key))
        return ParamResult(False, old, f"{spec.id} = {v:g} refused: {e.reason} "
                           f"(bounds {rng})")
    core.set_config(cfg)  # type: ignore[arg-type]  # the role's own config model
    now = param_value(core, spec, plan_speed)
    return ParamResult(True, now, f"{spec.id} = {now:g} (was {old:g})")
