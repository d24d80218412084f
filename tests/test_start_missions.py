"""The three hard starts of issue 16 (configs/missions/start_*.toml), run in-process with
the in-process simulator: the follower ends behind the leaders, never comes within 4 m of
one (ground truth), and reports acquiring until its estimate passed the robust start's
check (never in_formation on a wrong one)."""

from __future__ import annotations

import functools
import math

import pytest
from conftest import MISSIONS

from sitl.results.start_scores import start_score, truth_formation_frame
from sitl.simulate import simulate_mission

D = 13.0
SETTLE = 60.0


@functools.cache
def run(name: str):
    return simulate_mission(str(MISSIONS / f"{name}.toml"), seed=1)


@pytest.mark.parametrize("name", ["start_ahead", "start_beside", "start_far"])
def test_a_hard_start_converges_behind_without_closing_on_a_leader(name: str) -> None:
    res = run(name)
    sc = start_score(res, D, SETTLE)
    assert sc.closest >= 4.0
    assert sc.behind_at_end and math.isfinite(sc.t_settled)
    # acquiring from the first range, in_formation only later, and only when truly there
    assert sc.modes[:2] == ("waiting", "acquiring")
    assert "in_formation" in sc.modes and not sc.wrong_in_formation
    assert sc.t_in_formation > sc.t_settled - 30.0  # not in formation long before settling
    qx, qy = truth_formation_frame(res.truth)
    assert qx[-1] == pytest.approx(-math.sqrt(3) / 2 * D, abs=2.5) and abs(qy[-1]) < 2.5


def test_the_start_in_front_is_in_front_and_stays_acquiring_until_it_is_behind() -> None:
    """At the goal's mirror the ranges are those of the goal: the old estimator settled
    behind while the follower stayed in front. The robust start keeps it acquiring until
    it is behind; its mode has no in_formation while the truth is in front."""
    res = run("start_ahead")
    qx, _ = truth_formation_frame(res.truth)
    t = res.truth["t"]
    assert qx[0] > 10.0  # starts in front
    crossed = float(t[next(k for k, x in enumerate(qx) if x < 0.0)])
    first_in_formation = next(tr for tr, s, m, _ in res.modes if s == 1 and m == "in_formation")
    assert first_in_formation > crossed
