"""Scoring a run from ground truth: eps/delta and the "following" criterion, on synthetic
truth tables whose errors are known by construction.

The leaders go north at 0.5 m/s on x2 = x3 = v t, leader 2 (port) at y = -d/2, leader 3
(starboard) at y = +d/2; the follower's goal is L = sqrt(3)/2 d behind their midpoint, where
both ranges are exactly d (L^2 + (d/2)^2 = d^2). A follower ``back`` metres further behind
the goal on the centre line has z2 = z3 = hypot(L + back, d/2), so eps = that - d, delta = 0.
Local NED metres, headings in rad, times in s; rows every 0.1 s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.mission import Criteria
from sitl.results.metrics import (
    behind_leaders,
    check_criteria,
    compute_metrics,
    formation_bounds,
    in_formation,
)
from sitl.world import TRUTH_COLUMNS

D = 13.0
L = math.sqrt(3.0) / 2.0 * D
V = 0.5
SETTLE = 60.0
N = 3001  # rows: t = 0 .. 300 s
T = np.arange(N) / 10.0


def back_for_eps(eps: float) -> float:
    """How far behind the goal [m] (on the centre line) the follower has this eps [m]."""
    return math.sqrt((D + eps) ** 2 - (D / 2) ** 2) - L


def truth(back: np.ndarray, lateral: np.ndarray | float = 0.0) -> np.ndarray:
    """A truth table: follower ``back`` [m] behind its goal and ``lateral`` [m] to starboard."""
    tab = np.zeros(N, dtype=[(c, "f8") for c in TRUTH_COLUMNS])
    tab["t"] = T
    for i, y in ((2, -D / 2), (3, D / 2)):
        tab[f"x{i}"], tab[f"y{i}"], tab[f"u{i}"] = V * T, y, V
    tab["x1"] = V * T - L - back
    tab["y1"] = lateral
    tab["u1"] = V
    return tab  # all headings 0: north


def metrics(tab: np.ndarray, criteria: Criteria | None = None) -> dict:
    return compute_metrics(tab, D, SETTLE, criteria or Criteria())


AFTER = T >= SETTLE
N_AFTER = int(AFTER.sum())  # 2401 rows from 60 s to 300 s


def test_synthetic_geometry_gives_the_intended_errors() -> None:
    m = metrics(truth(np.full(N, back_for_eps(27.0))))
    assert m["eps_max"] == pytest.approx(27.0, abs=1e-9)
    assert m["eps_rms"] == pytest.approx(27.0, abs=1e-9)
    assert m["delta_max"] == pytest.approx(0.0, abs=1e-9)
    at_goal = metrics(truth(np.zeros(N)))
    assert at_goal["eps_max"] == pytest.approx(0.0, abs=1e-9)


def test_a_good_run_is_following_all_the_time() -> None:
    """Follower around its goal: eps within +-1 m, delta within +-1.5 m (lateral wobble)."""
    wobble = np.sin(2 * np.pi * T / 40.0)
    m = metrics(truth(0.8 * wobble, 1.0 * np.cos(2 * np.pi * T / 25.0)))
    assert m["eps_max"] < 1.0 and m["delta_max"] < 1.6
    assert m["following_fraction"] == 1.0 and m["following"] is True
    assert check_criteria(m, Criteria()) == []


def test_a_run_that_only_ends_well_is_not_following() -> None:
    """eps 20 m until 240 s, at the goal after: the last row (and the last 60 s) look fine,
    but it held formation only for the rows from 240 s to 300 s: 601 of 2401."""
    back = np.where(T < 240.0, back_for_eps(20.0), 0.0)
    m = metrics(truth(back))
    assert bool(behind_leaders(truth(back))[-1])  # the old "last row behind" said following
    assert m["converged"] is True
    assert m["following_fraction"] == pytest.approx(601 / N_AFTER, abs=1e-12)
    assert m["following"] is False
    failed = check_criteria(m, Criteria())
    assert len(failed) == 1 and "following_fraction = 0.250 < 0.95" in failed[0]


def test_a_run_27_m_behind_is_not_following() -> None:
    """eps = 27 m all the way (the paper's variant on the harsh mission): behind the leaders,
    but nowhere near the formation."""
    m = metrics(truth(np.full(N, back_for_eps(27.0))))
    assert m["following_fraction"] == 0.0 and m["following"] is False
    assert any("following_fraction" in f for f in check_criteria(m, Criteria()))
    relaxed = Criteria(require_following=False, require_converged=False)
    assert check_criteria(m, relaxed) == []


def test_a_follower_ahead_of_the_leaders_is_not_in_formation() -> None:
    """Mirrored ahead of the leaders both ranges are d (eps = delta = 0), but it leads."""
    tab = truth(np.full(N, -2.0 * L))
    eps_ok = metrics(tab)
    assert eps_ok["eps_max"] == pytest.approx(0.0, abs=1e-9)
    assert not behind_leaders(tab).any()
    assert eps_ok["following_fraction"] == 0.0 and eps_ok["following"] is False


def test_rows_before_the_settle_time_do_not_count() -> None:
    back = np.where(T < SETTLE, back_for_eps(20.0), 0.0)
    assert metrics(truth(back))["following_fraction"] == 1.0


@pytest.mark.parametrize(("bad_rows", "following"), [(96, True), (144, False)])
def test_the_threshold_is_a_fraction_of_the_time_after_settling(
    bad_rows: int, following: bool
) -> None:
    """96 of 2401 rows out (4.0 %): 0.960 >= 0.95; 144 out (6.0 %): 0.940 < 0.95."""
    back = np.zeros(N)
    first = int(np.argmax(AFTER)) + 100
    back[first:first + bad_rows] = back_for_eps(5.0)
    m = metrics(truth(back))
    assert m["following_fraction"] == pytest.approx(1 - bad_rows / N_AFTER, abs=1e-12)
    assert m["following"] is following
    assert metrics(truth(back), Criteria(following_fraction_min=0.9))["following"] is True


def test_in_formation_bounds_come_from_the_criteria() -> None:
    """|eps| and |delta| bounds: eps_max / delta_max where set, else converge_tol."""
    assert formation_bounds(Criteria()) == (2.0, 2.0)
    assert formation_bounds(Criteria(delta_max=4.0)) == (2.0, 4.0)
    assert formation_bounds(Criteria(eps_max=5.0, delta_max=3.0, converge_tol=1.0)) == (5.0, 3.0)
    tab = truth(np.full(N, back_for_eps(3.0)))  # eps = 3 m
    assert not in_formation(tab, D, Criteria()).any()
    assert in_formation(tab, D, Criteria(eps_max=3.5)).all()
    # delta: 3 m lateral offset to starboard makes leader 2 (port) farther: delta < 0
    lat = truth(np.zeros(N), 3.0)
    z2 = math.hypot(L, D / 2 + 3.0)
    z3 = math.hypot(L, D / 2 - 3.0)
    assert metrics(lat)["delta_max"] == pytest.approx(z2 - z3, abs=1e-9)
    assert not in_formation(lat, D, Criteria(eps_max=5.0)).any()  # |delta| = 2.94 m > 2 m
    assert in_formation(lat, D, Criteria(eps_max=5.0, delta_max=3.0)).all()


def test_a_run_shorter_than_the_settle_time_is_an_error() -> None:
    with pytest.raises(ValueError, match="settle"):
        compute_metrics(truth(np.zeros(N)), D, 400.0, Criteria())
