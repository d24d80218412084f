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

from medusa_onboard.roles.follower_telemetry import ESTIMATE_COLUMNS
from sitl.mission import Criteria
from sitl.physics.channel import OutlierLeg
from sitl.results.metrics import (
    behind_leaders,
    check_criteria,
    compute_metrics,
    estimator_errors,
    formation_bounds,
    in_formation,
    true_ranges,
)
from sitl.results.scoring import RANGE_COLUMNS, as_table, gate_counts, mark_outliers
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


# --- the estimator's own errors --------------------------------------------------------------


def test_estimator_errors_against_the_truth() -> None:
    """Estimates offset by +0.3 m (z2), -0.4 m (z3) and 2 deg (psi_f) after settling (wild
    before): those are the rms errors. The leaders head 180 deg - 1 deg and the estimate
    says -180 deg + 1 deg: 2 deg, wrapped."""
    tab = truth(0.5 * np.sin(T / 9.0), 0.7 * np.cos(T / 13.0))
    tab["psi2"] = tab["psi3"] = math.pi - math.radians(1.0)
    z2, z3 = true_ranges(tab)
    est = np.zeros(N, dtype=[(c, "f8") for c in ESTIMATE_COLUMNS])
    est["t"] = T
    est["z2_hat"] = z2 + np.where(AFTER, 0.3, 50.0)
    est["z3_hat"] = z3 - 0.4
    est["psi_f_hat"] = -math.pi + math.radians(1.0)
    e = estimator_errors(est, tab, SETTLE)
    assert e["z2_err_rms"] == pytest.approx(0.3, abs=1e-9)
    assert e["z3_err_rms"] == pytest.approx(0.4, abs=1e-9)
    assert e["psi_f_err_rms_deg"] == pytest.approx(2.0, abs=1e-9)
    # estimates on another time grid (the daemon's log): the truth is interpolated
    half = est[::5].copy()
    half["t"] += 0.05
    half["z2_hat"] = np.interp(half["t"], T, z2) + 0.3
    assert estimator_errors(half, tab, SETTLE)["z2_err_rms"] == pytest.approx(0.3, abs=1e-9)
    # never ranged: nan, not a number that looks fine
    est["z3_hat"] = math.nan
    assert math.isnan(estimator_errors(est, tab, SETTLE)["z3_err_rms"])


# --- outliers through the gate ------------------------------------------------------------


def _range_log(rows: list[tuple[float, int, bool]]) -> np.ndarray:
    """A range table: (t_mid [s], leader, accepted) per row, other columns filler."""
    return as_table([(tm + 0.6, tm, leader, 13.0, 13.0, 13.0, float(acc), 0.0, math.nan)
                     for tm, leader, acc in rows], RANGE_COLUMNS)


def test_outlier_legs_mark_their_exchange_and_the_gate_is_counted() -> None:
    """Exchanges every 2 s (leader 2 at 0, 4, 8 s, leader 3 at 2, 6 s; t_mid = t_tx + 0.3 s,
    t_rx = t_tx + 0.6 s). Legs: the ping of 4 s delayed at leader 2, the reply of 6 s
    delayed at the follower, the ping of 2 s (to 3) delayed at leader 2 which ignored it,
    a reply of 8 s heard by leader 3, and a ping of 10 s whose exchange was lost."""
    log = _range_log([(0.3, 2, True), (2.3, 3, True), (4.3, 2, True), (6.3, 3, False),
                      (8.3, 2, False)])
    legs = [
        OutlierLeg(4.0, 4.31, 1, 2, 5.0),
        OutlierLeg(6.4, 6.6, 3, 1, 3.0),
        OutlierLeg(2.0, 2.3, 1, 2, 4.0),
        OutlierLeg(8.4, 8.41, 2, 3, 2.0),
        OutlierLeg(10.0, 10.3, 1, 2, 6.0),
    ]
    mark_outliers(log, legs, reply_timeout=1.9)
    assert log["outlier"].tolist() == [0, 0, 1, 1, 0]
    assert gate_counts(log) == {"outliers_total": 2, "outliers_accepted": 1,
                                "true_ranges_rejected": 1}
    mark_outliers(log, None, reply_timeout=1.9)  # the shell has no record: unknown
    assert all(math.isnan(v) for v in gate_counts(log).values())
