"""The depth plan: evaluation by hand, the TOML form, and the load-time checks' messages."""

from __future__ import annotations

import math
import tomllib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from medusa_onboard.common.config import ConfigError, validate
from medusa_onboard.control.depth_checks import DepthLimits, check_depth_plan, step_time
from medusa_onboard.control.depth_control import DepthControlGains, vertical_speed
from medusa_onboard.control.vehicle_model import Heave, VehicleModel
from medusa_onboard.guidance.depth_plan import DepthPlanConfig

MODEL = VehicleModel()


def plan(*segs: tuple) -> DepthPlanConfig:
    keys = ("at", "depth", "rate")
    return DepthPlanConfig(plan=[dict(zip(keys, s, strict=False)) for s in segs])


def test_empty_plan_is_the_surface() -> None:
    p = DepthPlanConfig()
    assert p.plan == [] and not p.dives
    assert p.reference(0.0) == (0.0, 0.0) and p.reference(1e6) == (0.0, 0.0)


def test_steps_and_ramps_by_hand() -> None:
    # 5 m step at 0, ramp to 15 m at 0.1 m/s from 120 s, back to 5 m step at 300 s, surface 400.
    p = plan((0, 5), (120, 15, 0.1), (300, 5), (400, "surface"))
    assert p.dives and p.deepest() == 15.0
    assert p.reference(0.0) == (5.0, 0.0)
    assert p.reference(119.9) == (5.0, 0.0)
    z, w = p.reference(170.0)  # 50 s into the ramp: 5 + 5 m, moving down
    assert z == pytest.approx(10.0) and w == 0.1
    assert p.reference(220.0) == (15.0, 0.0)  # 100 s: the 10 m are done
    assert p.reference(299.0) == (15.0, 0.0)
    assert p.reference(300.0) == (5.0, 0.0)
    assert p.reference(400.0) == (0.0, 0.0)


def test_before_the_first_segment_is_the_surface() -> None:
    p = plan((30, 8))
    assert p.reference(29.0) == (0.0, 0.0)
    assert p.reference(30.0) == (8.0, 0.0)


def test_ramp_up_and_an_unfinished_ramp() -> None:
    # Ramp 0 -> 20 m at 0.2 m/s from 0 (100 s needed), but the next segment at 50 s ramps up
    # to 4 m at 0.1 m/s from where the reference is then (10 m).
    p = plan((0, 20, 0.2), (50, 4, 0.1))
    assert p.reference(25.0) == (pytest.approx(5.0), 0.2)
    z, w = p.reference(60.0)
    assert z == pytest.approx(9.0) and w == -0.1
    assert p.reference(110.0) == (4.0, 0.0)


def test_toml_form_and_bad_input() -> None:
    text = """
[[plan]]
at = 0
depth = 5
[[plan]]
at = 120
depth = 15
rate = 0.1
"""
    p = validate(DepthPlanConfig, tomllib.loads(text), "m.toml", "follower.core.depth")
    assert p.reference(170.0)[0] == pytest.approx(10.0)
    bad = {"plan": [{"at": 10, "depth": 5}, {"at": 10, "depth": 6}]}
    with pytest.raises(ConfigError, match=r"m\.toml: follower\.core\.depth.*time order"):
        validate(DepthPlanConfig, bad, "m.toml", "follower.core.depth")
    with pytest.raises(ConfigError, match=r"follower\.core\.depth\.plan\.0\.rate"):
        validate(DepthPlanConfig, {"plan": [{"at": 0, "depth": 5, "rate": 0}]}, "m.toml",
                 "follower.core.depth")
    with pytest.raises(ConfigError, match=r"plan\.0\.depth"):
        validate(DepthPlanConfig, {"plan": [{"at": 0, "depth": "deep"}]}, "m.toml",
                 "follower.core.depth")


# ---------------------------------------------------------------- load-time checks
D = 13.0  # the formation's side [m]
LEADER_Z = 0.5  # the leaders' transducers [m]


def check(p: DepthPlanConfig, limits: DepthLimits | None = None, d: float = D,
          model: VehicleModel = MODEL) -> list[tuple[str, str]]:
    return check_depth_plan(p, model, d, LEADER_Z, limits or DepthLimits())


def test_the_dive_profile_is_flyable() -> None:
    assert check(plan((0, 5), (120, 15, 0.1), (300, 5), (400, 0))) == []
    assert check(DepthPlanConfig()) == []


def test_vertical_speed_from_heave() -> None:
    # 80 % thrust: 2 x 23.04 N; down against the 4 N buoyancy, up with it.
    down, up = vertical_speed(MODEL, 0.8, True), vertical_speed(MODEL, 0.8, False)
    for w, net in ((down, 46.08 - 4.0), (up, 46.08 + 4.0)):
        assert 55.1 * w + 101.0 * w * w == pytest.approx(net, rel=1e-4)
    assert down == pytest.approx(0.428, abs=1e-3) and up == pytest.approx(0.482, abs=1e-3)
    weak = VehicleModel(heave=Heave(buoyancy=100.0))
    assert vertical_speed(weak, 0.8, True) == 0.0


def test_depth_beyond_the_limits_and_negative() -> None:
    out = check(plan((0, -1), (100, 50)), DepthLimits(max_depth=30.0), d=100.0)
    assert out == [
        ("follower.core.depth.plan.0.depth",
         "-1 m is above the surface (depth is positive down, \"surface\" = 0)"),
        ("follower.core.depth.plan.1.depth",
         "50 m is deeper than the depth limit 30 m less its margin 1 m (29 m)"),
    ]
    # The mission's limit never goes below the hull's rating (100 m).
    out = check(plan((0, 150)), DepthLimits(max_depth=200.0), d=1000.0)
    assert out == [("follower.core.depth.plan.0.depth",
                    "150 m is deeper than the depth limit 100 m less its margin 1 m (99 m)")]


def test_ramp_faster_than_the_vehicle() -> None:
    out = check(plan((0, 5, 0.35)))
    assert out == [("follower.core.depth.plan.0.rate",
                    "0.35 m/s is faster than the vehicle can dive (0.30 m/s: the lower of "
                    "the controller's w_max and the speed at 80% thrust)")]
    # With a faster controller the thrust bound (0.43 m/s down) is the one that applies.
    fast = DepthControlGains(w_max=1.0)
    out = check_depth_plan(plan((0, 5, 0.45)), MODEL, D, LEADER_Z, DepthLimits(), fast)
    assert out[0][0] == "follower.core.depth.plan.0.rate" and "0.43 m/s" in out[0][1]
    assert check_depth_plan(plan((0, 5, 0.42)), MODEL, D, LEADER_Z, DepthLimits(), fast) == []


def test_step_or_ramp_not_done_in_time() -> None:
    g = DepthControlGains()
    # 10 m step: 10 / 0.3 + 0.3 / 0.05 = 39.3 s; 0.5 m step: 2 sqrt(0.5 / 0.05) = 6.3 s.
    assert step_time(10.0, g) == pytest.approx(10 / 0.3 + 6.0)
    assert step_time(0.5, g) == pytest.approx(2 * math.sqrt(10.0))
    out = check(plan((0, 10), (30, 12)))
    assert out == [("follower.core.depth.plan.1.at",
                    "begins 30 s after segment 0, whose change of +10 m takes 39 s")]
    out = check(plan((0, 10, 0.1), (60, 5)))  # the ramp needs 100 s
    assert out == [("follower.core.depth.plan.1.at",
                    "begins 60 s after segment 0, whose change of +10 m takes 100 s")]
    assert check(plan((0, 10), (40, 12))) == []


def test_slant_ratio_bound() -> None:
    # h / r >= 0.5 <=> dz <= sqrt(3) d: 22.5 m for d = 13 m (leaders at 0.5 m: depth 23.0).
    assert check(plan((0, 22.9))) == []
    out = check(plan((0, 23.2)))
    assert out == [("follower.core.depth.plan.0.depth",
                    "23.2 m: the leaders' transducers at 0.5 m and the side d = 13 m give "
                    "h / r = 0.497, under 0.5 (the range noise amplified 2.0 x in the "
                    "horizontal triangle)")]
    out = check(plan((0, 40)))
    assert out[0][1].startswith("40 m: ") and "h / r = 0.313" in out[0][1]


@given(
    st.lists(st.tuples(st.floats(1.0, 200.0), st.floats(0.0, 50.0),
                       st.one_of(st.none(), st.floats(0.01, 0.5))), min_size=1, max_size=6),
    st.floats(0.0, 1500.0),
)
def test_reference_moves_at_most_at_the_ramp_rate(segs, t) -> None:
    """Between two instants 0.1 s apart inside one ramp the reference moves by rate x 0.1 s at
    most, with the sign of its rate; it always lies between the plan's depths (and 0)."""
    at, rows = 0.0, []
    for gap, depth, rate in segs:
        rows.append({"at": at, "depth": depth, "rate": rate})
        at += gap
    p = DepthPlanConfig(plan=rows)
    z0, w0 = p.reference(t)
    z1, _ = p.reference(t + 0.1)
    lo = min([0.0] + [r["depth"] for r in rows])
    assert lo - 1e-9 <= z0 <= p.deepest() + 1e-9
    starts = [r["at"] for r in rows]
    if w0 != 0.0 and not any(t < a <= t + 0.1 for a in starts):
        assert 0.0 <= (z1 - z0) * math.copysign(1.0, w0) <= abs(w0) * 0.1 + 1e-9
