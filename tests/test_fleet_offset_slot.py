"""One follower on an offset slot through the lawnmower's first turn (issue 19,
docs/fleet-accuracy.md): the slot law keeps eps_rms at the paper apex's 0.13 m or under
(seed 6, 480 s: front-port 0.12 m, max |eps| 0.26 m; rear-starboard 0.10 / 0.30 m) where
the apex's law on those slots gave 0.18 / 0.47 m and 0.34 / 0.99 m."""

from __future__ import annotations

from pathlib import Path

import pytest

from sitl.mission import load_mission
from sitl.simulate import Simulation

MISSIONS = Path(__file__).resolve().parents[1] / "configs" / "missions"


@pytest.mark.parametrize("offset", [(9.0, -4.5), (18.0, 4.5)], ids=["front-port", "rear-stbd"])
def test_a_follower_on_an_offset_slot_keeps_the_targets_through_a_turn(offset):
    slot = {"name": "offset", "offset": list(offset)}
    lm = load_mission(MISSIONS / "paper_lawnmower_owtt.toml", seed=6, overrides={
        "duration": 480.0,  # the first leg (240 s) and the first half circle (190 s)
        "fleet": {"followers": [{"id": 1, "slot": slot, "clock_drift_ppm": 1.0}]}})
    m = Simulation(lm).run().metrics
    assert m["eps_rms"] <= 0.15 and m["eps_max"] <= 0.45, m
    assert m["delta_p95"] <= 0.6 and m["delta_max"] <= 1.5, m  # issue 19's K = 4 targets
