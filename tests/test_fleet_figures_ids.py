"""The one-follower figures and scores with leaders other than 2 and 3 (``ranging.leaders
= [5, 6]``): before, ``simulate`` of one follower failed in its scores (no field x2) and
the fleet's range figure drew no range (its rows named leaders 5 and 6, the figure 2 and
3)."""

from __future__ import annotations

import numpy as np

from sitl.cli import main
from sitl.results.fleet import paper_result, rows_of
from sitl.simulate import simulate_mission

LEADERS_56 = """
duration = 120.0
[ranging]
leaders = [5, 6]
"""


def test_one_follower_behind_leaders_5_and_6_is_scored_and_drawn(mission_file, tmp_path):
    mission = mission_file(LEADERS_56, extends="paper_lawnmower_improved.toml")
    out = tmp_path / "out"
    assert main(["simulate", str(mission), "--out", str(out), "--quiet"]) in (0, 1)
    for fig in ("fig_paths.png", "fig_errors.png", "fig_ranges.png", "fig_speed_heading.png"):
        assert (out / fig).stat().st_size > 0


def test_the_figures_read_leaders_5_and_6_as_port_2_and_starboard_3(mission_file):
    mission = mission_file(LEADERS_56, extends="fleet_tdma_k2.toml")
    r = simulate_mission(str(mission), seed=1)
    ranges = rows_of(r.ranges, 4)
    view = paper_result(r, 4, (5, 6), rows_of(r.estimates, 4), ranges)
    assert set(np.unique(ranges["leader"])) == {5.0, 6.0}
    for new, old in ((2, 5), (3, 6)):  # every range drawn, on its leader's panel
        assert np.sum(view.ranges["leader"] == new) == np.sum(ranges["leader"] == old) > 0
    assert np.array_equal(view.truth["x2"], r.truth["x5"])
    assert np.array_equal(view.truth["x1"], r.truth["x4"])
