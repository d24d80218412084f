"""Depth faults end to end in the simulator (configs/missions/fault_depth_*.toml and
fault_vertical_thruster.toml): each is detected with its reason in the follower's mode log
and the vehicle surfaces on its buoyancy, deeper than the plan by no more than the loop
allows before the detection."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sitl.simulate import simulate_mission

MISSIONS = Path(__file__).resolve().parents[1] / "configs" / "missions"


@pytest.mark.parametrize("mission, reason, detect_by, deepest", [
    ("fault_depth_lost", "depth sensor lost: no valid reading for 2.0 s", 303.0, 10.5),
    ("fault_depth_stuck", "depth sensor stuck: ", 311.0, 5.5),
    ("fault_depth_offset", "depth sensor implausible: ", 301.0, 10.5),
    # 3.6 N against 4 N: it creeps up, 1 m off after ~95 s, then 20 s saturated
    ("fault_vertical_thruster", "vertical thrusters cannot hold depth", 430.0, 10.5),
])
def test_a_depth_fault_is_named_and_the_follower_surfaces(
        mission: str, reason: str, detect_by: float, deepest: float) -> None:
    r = simulate_mission(str(MISSIONS / f"{mission}.toml"), overrides={"duration": 600.0})
    rows = [m for m in r.modes if m[1] == 1 and m[3].startswith(f"depth: {reason}")]
    assert rows, [m for m in r.modes if m[1] == 1]
    t_fault = rows[0][0]
    assert 300.0 <= t_fault <= detect_by
    assert rows[0][3].endswith("vertical thrusters off, rising on the buoyancy")
    t, z = r.truth["t"], r.truth["z1"]
    after = t >= 300.0
    assert z[after].max() <= deepest
    assert z[-1] < 0.3, f"still at {z[-1]:.1f} m at the end"
    assert np.all(np.isfinite(z))
