"""Mission files: validation errors name the file, the key and the reason."""

import pytest

from medusa_onboard.common.config import ConfigError
from sitl.mission import load_mission

MINIMAL = """
name = "t"
[path.lawnmower]
start = [0.0, 0.0]
heading_deg = 0.0
leg_length = 100.0
spacing = 40.0
legs = 1
"""


def write(tmp_path, text, name="m.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_minimal_mission_gets_defaults(tmp_path):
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
def test_bad_values_are_reported_with_file_key_and_reason(tmp_path, extra, key, reason):
    top = extra if not extra.startswith("[") else ""
    p = write(tmp_path, top + MINIMAL + (extra if not top else ""))
    with pytest.raises(ConfigError) as e:
        load_mission(p)
    assert e.value.file == str(p)
    assert e.value.key.startswith(key)
    assert reason in e.value.reason


def test_syntax_error_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="TOML syntax"):
        load_mission(write(tmp_path, "name = \n"))
    with pytest.raises(ConfigError, match="file not found"):
        load_mission(tmp_path / "nope.toml")


def test_extends_merges_tables_and_detects_loops(tmp_path):
    write(tmp_path, MINIMAL, "base.toml")
    lm = load_mission(write(tmp_path, 'extends = "base.toml"\nname = "v"\n[formation]\nd = 15.0\n'))
    assert lm.mission.name == "v" and lm.mission.formation.d == 15.0
    assert lm.mission.path.lawnmower.leg_length == 100.0
    write(tmp_path, 'extends = "b.toml"\n', "a.toml")
    with pytest.raises(ConfigError, match="too deep"):
        load_mission(write(tmp_path, 'extends = "a.toml"\n', "b.toml"))


def test_shipped_missions_are_valid():
    from pathlib import Path

    missions = sorted((Path(__file__).parents[1] / "configs" / "missions").glob("*.toml"))
    assert len(missions) >= 4
    for p in missions:
        load_mission(p)
