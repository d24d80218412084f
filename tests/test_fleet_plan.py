"""The fleet in the plan: ids from [fleet], each follower's slot and core, refusals."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from medusa_onboard.common.config import ConfigError
from medusa_onboard.roles.plan import load_plan

MISSIONS = Path(__file__).resolve().parents[1] / "configs" / "missions"


def _write(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "fleet.toml"
    p.write_text(f'extends = "{MISSIONS / "paper_lawnmower.toml"}"\n' + body)
    return p


def test_without_fleet_one_follower_id_1_in_the_paper_slot():
    plan = load_plan(MISSIONS / "paper_lawnmower.toml")
    assert plan.follower_ids == (1,) and plan.leader_ids == (2, 3)
    assert plan.follower.slot is None and plan.follower.sysid == 1
    assert plan.slots[1].r2 == plan.slots[1].r3 == plan.formation.d
    assert plan.role_of(1) == "follower" and plan.role_of(3) == "leader"
    with pytest.raises(ValueError, match="none of"):
        plan.role_of(4)


def test_followers_get_their_ids_slots_and_own_overrides(tmp_path):
    p = _write(tmp_path, """
[[fleet.followers]]
id = 7
slot = { name = "port", offset = [14.0, -6.0] }
core = { stale_after = 30.0 }
[[fleet.followers]]
id = 9
slot = { name = "starboard", offset = [14.0, 6.0] }
""")
    plan = load_plan(p)
    assert plan.follower_ids == (7, 9)
    assert plan.vehicle_ids == (7, 9, 2, 3)
    assert plan.leader.followers == (7, 9)
    a, b = plan.followers[7], plan.followers[9]
    assert (a.sysid, b.sysid) == (7, 9) and a.followers == b.followers == (7, 9)
    assert a.stale_after == 30.0 and math.isinf(b.stale_after)
    r2, r3 = a.slot
    assert r2 < r3  # a port slot is nearer the port leader
    assert plan.ranging.owtt.followers == (7, 9)


@pytest.mark.parametrize("body, key, words", [
    ("[[fleet.followers]]\nid = 2\n", "fleet.followers", "is a leader"),
    ("[[fleet.followers]]\nid = 4\n[[fleet.followers]]\nid = 4\n", "fleet.followers",
     "repeat"),
    ("[[fleet.followers]]\nid = 4\nslot = { name = 'a', offset = [0.5, 0.0] }\n",
     "fleet.followers", "baseline"),
    ("[[fleet.followers]]\nid = 4\nslot = { name = 'a', offset = [11.0, 0.0] }\n"
     "[[fleet.followers]]\nid = 5\nslot = { name = 'b', offset = [14.0, 0.0] }\n",
     "fleet.followers", "apart"),
    ("[[fleet.followers]]\nid = 4\nslot = { name = 'a', ranges = [1.0, 30.0] }\n",
     "fleet.followers[0].slot", "triangle"),
    ("[ranging]\nscheme = 'broadcast'\nbroadcast = { timing = { sound_speed = 1480.0 } }\n",
     "ranging", "set it there once"),
])
def test_bad_fleets_are_refused_naming_the_key(tmp_path, body, key, words):
    with pytest.raises(ConfigError) as e:
        load_plan(_write(tmp_path, body))
    assert key in str(e.value) and words in str(e.value)


def test_scheme_tables_share_the_ranging_tables_values(tmp_path):
    plan = load_plan(_write(tmp_path, "[ranging]\nscheme = 'owtt'\nsound_speed = 1490.0\n"
                                      "[follower.core]\nestimator = 'owtt'\n"))
    assert plan.ranging.scheme == "owtt"
    assert plan.ranging.owtt.timing.sound_speed == 1490.0
    assert plan.ranging.broadcast.timing.sound_speed == 1500.0  # not the scheme: unused
    # a tdma max_range no owtt slot could hold is no concern of the unused owtt table
    assert load_plan(_write(tmp_path, "[ranging]\nmax_range = 1100.0\n")).ranging.max_range == 1100
