"""The missions added for benchmarks/formation_robustness.py (zigzag, long_legs): each loads,
its path is smooth and as its header says, the run can reach the end of the path within
``duration``, the leaders can keep abreast on its tightest turn within their surge limit, and
the improved follower of paper_lawnmower_improved.toml applies to it."""

from __future__ import annotations

import math
import tomllib

import pytest
from conftest import MISSIONS

from sitl.mission import load_mission

OWN = {  # file: (path length [m], tightest turn radius [m])
    "zigzag.toml": (440.0 + 4 * 20.0 * math.radians(120.0), 20.0),
    "long_legs.toml": (800.0 + 60.0 * math.pi, 60.0),
}


@pytest.mark.parametrize("name", sorted(OWN))
def test_own_mission_loads_and_its_path_is_valid(name):
    lm = load_mission(MISSIONS / name)
    m = lm.mission
    path = lm.plan.centre_path()
    length, radius = OWN[name]
    assert m.path.segments is not None and path.smooth
    assert path.length == pytest.approx(length, abs=1e-6)
    radii = [s.radius for s in path.segments if hasattr(s, "radius")]
    assert min(radii) == pytest.approx(radius)
    for lateral in lm.leader_offsets():  # both leaders' offset paths exist and stay smooth
        assert path.offset(lateral).smooth
    v, d = m.formation.speed, m.formation.d
    assert path.length / v < m.duration - m.settle_time  # the run ends at the path's end
    assert v * (radius + d / 2) / radius < lm.leader.u_max  # outer leader abreast on turns
    assert m.criteria.delta_max is not None and m.criteria.require_converged


@pytest.mark.parametrize("name", sorted(OWN))
def test_improved_variant_applies_to_own_mission(name):
    """As the benchmark applies it: the role cores' tables of the improved file."""
    with (MISSIONS / "paper_lawnmower_improved.toml").open("rb") as f:
        data = tomllib.load(f)
    variant = {role: {"core": data[role]["core"]} for role in ("follower", "leaders")
               if "core" in data.get(role, {})}
    lm = load_mission(MISSIONS / name, overrides=variant)
    core = data["follower"]["core"]
    assert lm.follower.formation.turn_feedforward == core["formation"]["turn_feedforward"]
    assert lm.follower.speed_prior == lm.mission.formation.speed
