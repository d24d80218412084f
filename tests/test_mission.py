"""Mission files: validation errors name the file, the key and the reason; a resolved
mission written back as TOML is the same mission."""

import math
import tomllib
from pathlib import Path

import pytest
from conftest import MISSIONS

from medusa_onboard.common.config import ConfigError
from sitl.mission import load_mission, to_toml

MINIMAL = """
name = "t"
[path.lawnmower]
start = [0.0, 0.0]
heading_deg = 0.0
leg_length = 100.0
spacing = 40.0
legs = 1
"""


@pytest.fixture
def write(tmp_path, mission_file):
    """``write(tmp_path, text, name)``: a mission file in this test's folder."""
    return lambda folder, text, name="m.toml": mission_file(text, name=name, folder=folder)


def test_minimal_mission_gets_defaults(tmp_path, write):
    lm = load_mission(write(tmp_path, MINIMAL))
    assert lm.mission.formation.d == 13.0
    assert lm.follower.d == 13.0
    assert lm.follower.speed_prior == 0.5  # the plan's formation speed, one place
    assert lm.leader_offsets() == (-6.5, 6.5)


@pytest.mark.parametrize(
    "extra, key, reason",
    [
        ("[formation]\nd = -1.0\n", "formation.d", "greater than 0"),
        ("[formation]\nspeeed = 0.5\n", "formation.speeed", "Extra inputs"),
        ("[channel]\nloss_prob = 1.5\n", "channel.loss_prob", "less than"),
        ("[follower.core.formation]\nksp = 0.1\nki = 0.5\n", "follower.core", "sqrt(3)/8"),
        ("[follower.core]\nd = 10.0\n", "follower.core.d", "set by the mission"),
        ("settle_time = 5000.0\n", "", "settle_time"),
        ("[ranging]\nturnaround = 0.3\n", "", "every reply would start late"),
    ],
)
def test_bad_values_are_reported_with_file_key_and_reason(tmp_path, extra, key, reason, write):
    top = extra if not extra.startswith("[") else ""
    p = write(tmp_path, top + MINIMAL + (extra if not top else ""))
    with pytest.raises(ConfigError) as e:
        load_mission(p)
    assert e.value.file == str(p)
    assert e.value.key.startswith(key)
    assert reason in e.value.reason


def test_syntax_error_and_missing_file(tmp_path, write):
    with pytest.raises(ConfigError, match="TOML syntax"):
        load_mission(write(tmp_path, "name = \n"))
    with pytest.raises(ConfigError, match="file not found"):
        load_mission(tmp_path / "nope.toml")


def test_extends_merges_tables_and_detects_loops(tmp_path, write):
    write(tmp_path, MINIMAL, "base.toml")
    lm = load_mission(write(tmp_path, 'extends = "base.toml"\nname = "v"\n[formation]\nd = 15.0\n'))
    assert lm.mission.name == "v" and lm.mission.formation.d == 15.0
    assert lm.mission.path.lawnmower.leg_length == 100.0
    write(tmp_path, 'extends = "b.toml"\n', "a.toml")
    with pytest.raises(ConfigError, match="too deep"):
        load_mission(write(tmp_path, 'extends = "a.toml"\n', "b.toml"))


def test_shipped_missions_are_valid():
    missions = sorted(MISSIONS.glob("*.toml"))
    assert len(missions) >= 4
    for p in missions:
        load_mission(p)


@pytest.mark.parametrize("name", sorted(p.name for p in MISSIONS.glob("*.toml")))
def test_resolved_mission_is_the_same_mission(name, tmp_path):
    """The run folder's mission.toml: extends chain merged, seed and overrides written out;
    loaded from a folder of its own it validates to the same mission and onboard plan."""
    lm = load_mission(MISSIONS / name, seed=11,
                      overrides={"follower": {"core": {"range_filter": {"rate_horizon": 6.5}}}})
    alone = tmp_path / "mission.toml"
    alone.write_text(lm.resolved_toml())
    again = load_mission(alone)
    assert "extends" not in tomllib.loads(alone.read_text())
    assert again.data == lm.data and again.mission == lm.mission
    assert again.mission.seed == 11 and again.follower.range_filter.rate_horizon == 6.5
    assert again.follower == lm.follower and again.leader == lm.leader


def test_toml_writer_round_trips_every_value_kind():
    data = {"name": 'quote " back\\slash\nnewline é', "n": -3, "big": 2**62, "yes": False,
            "x": 0.1, "tiny": 5e-324, "neg_zero": -0.0, "up": math.inf, "down": -math.inf,
            "list": [1.0, 2.5], "segments": [{"kind": "line", "to": [1.0, 2.0]}, {"kind": "arc"}],
            "dotted key": 1, "empty": {}, "t": {"only": {"tables": {"deep": 1}}, "v": 2}}
    assert tomllib.loads(to_toml(data)) == data
    with pytest.raises(TypeError, match="cannot write"):
        to_toml({"p": Path(".")})
