"""Slant ranges and the horizontal side (medusa_onboard/estimation/slant.py): hand-computed
values, the noise amplification r / h against a Monte Carlo, its cap under the leader, and
the slot check the follower's mission loader relies on.

Depth positive down [m]; dz = z_follower_transducer - z_leader_transducer; r slant, h
horizontal, both [m]."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from medusa_onboard.estimation.slant import (
    check_slot,
    horizontal,
    horizontal_sigma,
    impossible,
    measurement_variance,
    slant,
)


def test_the_triangle_by_hand() -> None:
    assert horizontal(13.0, 5.0) == pytest.approx(12.0)  # 5-12-13
    assert horizontal(13.0, -5.0) == pytest.approx(12.0)  # the leader below
    assert slant(12.0, 5.0) == pytest.approx(13.0)
    assert slant(horizontal(16.4, 10.0), 10.0) == pytest.approx(16.4)
    assert horizontal(5.0, 5.0) == 0.0


def test_a_zero_offset_is_the_range_itself() -> None:
    """Surface missions: no arithmetic on the range, bit for bit."""
    for r in (0.1, 13.0, 13.000000000000002, 1e5):
        assert horizontal(r, 0.0) == r and slant(r, 0.0) == r
        assert horizontal_sigma(r, 0.0, 0.4, 0.05) == 0.4


def test_a_range_shorter_than_the_offset_is_clamped_and_flagged() -> None:
    assert impossible(9.7, 10.0) and impossible(9.7, -10.0)
    assert horizontal(9.7, 10.0) == 0.0
    assert not impossible(10.0, 10.0) and not impossible(13.0, 0.0)


def test_the_sigma_is_the_first_order_one_away_from_the_vertical() -> None:
    """sigma_h = sqrt(r^2 s_r^2 + dz^2 s_dz^2) / h, checked by hand and against 200000
    noisy ranges and depths at d = 13 m, dz = 10 m (r / h = 1.26)."""
    r, dz, sr, sdz = math.hypot(13.0, 10.0), 10.0, 0.4, 0.05
    want = math.sqrt(r * r * sr * sr + dz * dz * sdz * sdz) / 13.0
    assert horizontal_sigma(r, dz, sr, sdz) == pytest.approx(want, rel=1e-12)
    rng = np.random.default_rng(3)
    rs = r + sr * rng.standard_normal(200_000)
    dzs = dz + sdz * rng.standard_normal(200_000)
    hs = np.sqrt(rs**2 - dzs**2)
    assert float(np.std(hs)) == pytest.approx(want, rel=0.02)


def test_the_sigma_is_capped_under_the_leader_and_still_covers_the_spread() -> None:
    """As h -> 0 the first-order sigma grows without bound; the cap sqrt(2 m) is finite,
    continuous with it, and above the real spread of h straight under the leader
    (Monte Carlo: the rms of the clamped h of noisy ranges at h = 0)."""
    dz, sr, sdz = 10.0, 0.4, 0.05

    def cap_at(r: float) -> float:
        return math.sqrt(2.0 * math.hypot(r * sr, dz * sdz))

    cap = cap_at(dz)
    assert horizontal_sigma(dz, dz, sr, sdz) == pytest.approx(cap)  # h = 0
    assert horizontal_sigma(dz - 1.0, dz, sr, sdz) == pytest.approx(cap_at(dz - 1.0))
    near = math.hypot(0.3, dz)  # m / h = 13.4 m would be above
    assert horizontal_sigma(near, dz, sr, sdz) == pytest.approx(cap_at(near))
    far = math.hypot(8.0, dz)
    assert horizontal_sigma(far, dz, sr, sdz) < cap_at(far)
    edge = math.hypot(math.hypot(dz * sr, dz * sdz) / cap, dz)  # where m / h meets the cap
    assert horizontal_sigma(edge, dz, sr, sdz) == pytest.approx(cap, rel=0.01)  # continuous
    rng = np.random.default_rng(4)
    rs = dz + sr * rng.standard_normal(100_000)
    dzs = dz + sdz * rng.standard_normal(100_000)
    hs = np.array([horizontal(a, b) for a, b in zip(rs, dzs, strict=True)])
    assert math.sqrt(float(np.mean(hs**2))) < cap


def test_a_slot_is_usable_while_the_amplification_is_within_bounds() -> None:
    ok = check_slot(13.0, 10.0, 2.0)
    assert ok.usable and ok.slant == pytest.approx(math.hypot(13.0, 10.0))
    assert ok.ratio == pytest.approx(ok.slant / 13.0) and "1.26" in ok.reason
    bad = check_slot(5.0, 20.0, 2.0)
    assert not bad.usable and bad.ratio == pytest.approx(math.hypot(5.0, 20.0) / 5.0)
    # the reason names the numbers and what would do: d >= 20 / sqrt(3) = 11.5 m
    assert "d = 5 m" in bad.reason and "dz = 20 m" in bad.reason and "11.5" in bad.reason
    assert check_slot(13.0, 0.0, 1.0).usable  # the surface: r / h = 1
    assert not check_slot(0.0, 10.0, 3.0).usable
    with pytest.raises(ValueError, match="max_ratio"):
        check_slot(13.0, 10.0, 0.9)
    with pytest.raises(ValueError, match="finite"):
        check_slot(13.0, math.nan, 2.0)


def test_the_measurement_variance_of_a_slant_range() -> None:
    """sigma^2 exactly at dz = 0; beside the leader (h = 8, dz = 6, r = 10, u = x) by hand:
    0.16 + 0.36 dz_var + (0.036 P_xx)^2 / 2; straight under it (H = 0), finite, the trace
    standing for u'Pu."""
    P = np.diag([4.0, 1.0, 0.01, 0.01])
    H = np.array([[0.8, 0.0, 0.0, 0.0]])  # (q - p) / r = (8, 0) / 10
    assert measurement_variance(0.4, 10.0, H, P, 0.0, 0.5) == 0.4**2
    k = 36.0 / 1000.0
    assert measurement_variance(0.4, 10.0, H, P, 6.0, 0.01) == pytest.approx(
        0.16 + 0.36 * 0.01 + 0.5 * (k * 4.0) ** 2)
    under = measurement_variance(0.4, 6.0, np.zeros((1, 4)), P, 6.0, 0.01)
    assert under == pytest.approx(0.16 + 0.01 + 0.5 * (5.0 / 6.0) ** 2)
    assert measurement_variance(0.4, 0.0, H, P, 1e-12, 0.0) == 0.4**2


@settings(max_examples=300, deadline=None)
@given(h=st.floats(0.0, 500.0), dz=st.floats(-100.0, 100.0))
def test_horizontal_undoes_slant(h: float, dz: float) -> None:
    """Round trip on any geometry the vehicles can have (max_depth 100 m), and the
    first-order sigma never below the range's own (r / h >= 1)."""
    r = slant(h, dz)
    assert r >= abs(dz) and not impossible(r, dz)
    assert horizontal(r, dz) == pytest.approx(h, abs=1e-6 * max(1.0, r))
    assert horizontal_sigma(r, dz, 0.3, 0.0) >= 0.3 * (1.0 - 1e-9)
