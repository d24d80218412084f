"""The parameter table (medusa_onboard/roles/params.py): ids, keys, bounds from the config
models, and a set checked like a mission file and in force on the core."""

from __future__ import annotations

import math
import pathlib

import pytest

from medusa_onboard.guidance.paths import Line, Path
from medusa_onboard.roles.follower import Follower
from medusa_onboard.roles.follower_config import FollowerConfig
from medusa_onboard.roles.leader import Leader, LeaderCoreConfig
from medusa_onboard.roles.params import (
    PARAMS,
    bounds,
    describe,
    find,
    float32,
    param_value,
    params_for,
    set_param,
)

SPEED = 0.5


def follower() -> Follower:
    return Follower(FollowerConfig(estimator="joint", speed_prior=SPEED))


def leader() -> Leader:
    return Leader(LeaderCoreConfig(), 2, Path([Line((0.0, 0.0), (0.0, 200.0))]), -6.5, SPEED,
                  neighbours=(3,))


def test_ids_fit_the_protocol_and_every_key_is_a_field_with_a_description() -> None:
    assert len({p.id for p in PARAMS}) == len(PARAMS)
    for p in PARAMS:
        assert 1 <= len(p.id) <= 16 and p.id == p.id.upper()
        for role in p.roles:
            assert describe(p, role), p.id  # units and meaning from the Field


@pytest.mark.parametrize("core", [follower(), leader()])
def test_setting_each_parameter_to_its_value_is_accepted_and_changes_nothing(core) -> None:
    for p in params_for(core):
        v = param_value(core, p, SPEED)
        res = set_param(core, p, v, SPEED)
        assert res.accepted is not p.read_only, (p.id, res.reason)
        assert res.value == v


def test_bounds_come_from_the_field_constraints() -> None:
    assert bounds("follower", "formation.khp") == (0.0, math.inf, False, False)  # gt=0
    assert bounds("follower", "inner_loops.yaw_kp") == (0.0, math.inf, True, False)  # ge=0
    assert bounds("follower", "modes.lost_after")[0] == 0.0


def test_a_set_is_in_force_on_the_component_and_stored_as_float32() -> None:
    f = follower()
    res = set_param(f, find("EST_RNG_SD"), 0.6, SPEED)
    assert res.accepted and res.value == float32(0.6) == f.estimate.joint.cfg.range_sigma
    assert f.estimate.joint._R[0, 0] == pytest.approx(0.36)
    res = set_param(f, find("MODE_LOST_AFT"), 20.0, SPEED)
    assert res.accepted and f.modes.cfg.lost_after == 20.0
    xi = f.formation.xi = 0.3
    assert set_param(f, find("FORM_KSP"), 0.2, SPEED).accepted
    assert f.formation.g.ksp == float32(0.2) and f.formation.xi == xi  # the state is kept
    lead = leader()
    assert set_param(lead, find("CO_K"), 0.2, SPEED).accepted and lead.coordinator._k == \
        float32(0.2)
    assert set_param(lead, find("PF_LOOKAHEAD"), 8.0, SPEED).accepted
    assert lead.follower_pf._delta == 8.0


@pytest.mark.parametrize(("pid", "value", "why"), [
    ("FORM_KHP", 0.0, "greater than 0"),
    ("FORM_KI", 0.1, "sqrt(3)/8"),  # the model's stability check
    ("MODE_LEAVE_TOL", 1.0, "at least in_formation_tol"),
    ("FORM_D", -1.0, "d = -1"),
    ("SYSID_THISMAV", 5.0, "read-only"),
    ("FORM_SPEED", 1.0, "read-only"),
    ("FORM_KSP", math.nan, "not a number"),
])
def test_a_refused_set_keeps_the_value_and_says_why(pid: str, value: float, why: str) -> None:
    f = follower()
    before = param_value(f, find(pid), SPEED)
    res = set_param(f, find(pid), value, SPEED)
    assert not res.accepted and res.value == before and why in res.reason
    assert param_value(f, find(pid), SPEED) == before


def test_a_parameter_of_the_other_role_is_refused() -> None:
    res = set_param(leader(), find("FORM_KSP"), 0.2, SPEED)
    assert not res.accepted and "not a leader parameter" in res.reason


def test_the_ground_station_page_lists_every_parameter() -> None:
    page = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "ground-station.md")
    text = page.read_text()
    for p in PARAMS:
        assert f"| `{p.id}` |" in text, p.id


def _turning_path() -> Path:
    from medusa_onboard.guidance.paths import Arc

    return Path([Line((0.0, 0.0), (0.0, 100.0)),
                 Arc((-20.0, 100.0), 20.0, 0.0, math.pi)])


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan, 1e30, 1e300, 600.0])
def test_form_d_refuses_what_no_formation_can_be_and_keeps_the_side(value: float) -> None:
    """FORM_D = inf, nan, 1e30 (item 10: the follower stopped): refused, d unchanged.
    1e30 and 600 m are beyond the ranging's max_range (500 m): every range would be
    invalid."""
    f = follower()
    res = set_param(f, find("FORM_D"), value, SPEED)
    assert not res.accepted and res.value == 13.0 and f.cfg.d == 13.0
    assert "finite" in res.reason or "max_range" in res.reason or "number" in res.reason


def test_form_d_is_refused_when_the_path_cannot_be_offset_by_half_of_it() -> None:
    """The follower checks the leaders' rule too (a turn tighter than d/2), so one
    vehicle never takes a side the other two refuse."""
    f = follower()
    res = set_param(f, find("FORM_D"), 50.0, SPEED, _turning_path())
    assert not res.accepted and "tighter" in res.reason and f.cfg.d == 13.0
    assert set_param(f, find("FORM_D"), 30.0, SPEED, _turning_path()).accepted


@pytest.mark.parametrize("core", [follower(), leader()])
def test_no_parameter_takes_an_infinity_unless_inf_is_its_default(core) -> None:
    from medusa_onboard.roles.params import role_of

    for spec in params_for(core):
        if spec.read_only:
            continue
        before = param_value(core, spec, SPEED)
        res = set_param(core, spec, math.inf, SPEED)
        default = math.isinf(float(describe_default(role_of(core), spec.key)))
        assert res.accepted == default, spec.id
        if not res.accepted:
            assert res.value == before and "finite" in res.reason
    assert set_param(follower(), find("MODE_ABORT_AFT"), math.inf, SPEED).accepted


def describe_default(role: str, key: str) -> float:
    from medusa_onboard.roles.params import field_info

    return field_info(role, key).default
