"""The fleet missions' layouts (issue 19, docs/fleet-accuracy.md): slots given as offsets
exactly the spacing bound apart are accepted (fleet_k6.toml's rows), closer ones refused."""

from __future__ import annotations

from pathlib import Path

import pytest

from medusa_onboard.guidance.slots import SlotBounds, slot_from_offset, slot_problems
from sitl.mission import load_mission

MISSIONS = Path(__file__).resolve().parents[1] / "configs" / "missions"
D = 13.0


def test_offsets_exactly_the_bound_apart_are_accepted_and_closer_refused():
    bounds = SlotBounds()  # 2 x 1.5 + 4 = 7 m
    a = slot_from_offset("a", 10.0, 0.0, D)
    assert slot_problems([a, slot_from_offset("b", 10.0, -7.0, D)], bounds) == []
    close = slot_problems([a, slot_from_offset("b", 10.0, -6.99, D)], bounds)
    assert len(close) == 1 and "6.99 m apart" in close[0]


def test_the_k6_missions_slots_are_accepted_and_clear_the_guard():
    """fleet_k6.toml's front row, 10 m behind, is 10.0 m from its leader: 1.8 m above the
    follower guard's 8.2 m trigger (at 9 m behind it was 0.8 m and the guard tripped)."""
    plan = load_mission(MISSIONS / "fleet_k6_broadcast.toml").plan
    nearest = min(min(abs(complex(*s.position) - complex(0.0, side * D / 2)) for side in (-1, 1))
                  for s in plan.slots.values())
    assert len(plan.slots) == 6 and nearest == pytest.approx(10.01, abs=0.01)
