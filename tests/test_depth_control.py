"""The depth loop in closed loop with the heave equation (vehicle_model.Heave).

The closed loop is benchmarks/depth_control.py's :func:`fly` (world at dt = 0.01 s, the
two vertical thrusters through ``ThrusterDrive``, controller at 10 Hz on the depth read
with 2 cm of Gaussian noise, seeded). Bounds are the measured figures with a margin
(measured values in the comments; the table is in benchmarks/README.md).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from medusa_onboard.control.depth_control import DepthControl, DepthControlGains
from medusa_onboard.control.vehicle_model import VehicleModel

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from depth_control import PROFILE, fly, p95, profile, ramp, step_figures  # noqa: E402

MODEL = VehicleModel()


@pytest.fixture(scope="module")
def dive() -> list[tuple[float, float, float, float, bool]]:
    return fly(400.0, profile)


def test_dive_profile_tracks_the_flown_reference(dive) -> None:
    # From 20 s after each step the depth follows the reference model (the step as flown,
    # at w_max 0.3 m/s): p95 |z - z_d| measured 0.014-0.041 m.
    prev = 0.0
    for at, target in PROFILE:
        assert step_figures(dive, at, prev, target)["p95_track"] <= 0.1, at
        prev = target


@pytest.mark.parametrize(
    "at, prev, target, settle",
    # Settled within 0.3 m of the new depth after (measured): 18.7 s for 5 m, 35.4 s for
    # 10 m (at 0.3 m/s the 10 m take 33 s; in 20 s they would need 0.5 m/s = 92 % thrust).
    [(0.0, 0.0, 5.0, 21.0), (100.0, 5.0, 15.0, 38.0), (200.0, 15.0, 5.0, 38.0),
     (300.0, 5.0, 0.0, 21.0)],
)
def test_dive_profile_steps_settle_without_overshoot(dive, at, prev, target, settle) -> None:
    f = step_figures(dive, at, prev, target)
    assert f["settle"] <= settle
    assert f["overshoot"] <= 0.15  # measured 0.059 m at most
    if abs(target - prev) <= 5.0:  # the 5 m steps: p95 within 0.3 m from 20 s on
        assert f["p95_depth"] <= 0.3  # measured 0.005-0.022 m
    seg = [abs(z - target) for t, z, *_ in dive if at + settle <= t < at + 100.0]
    assert max(seg) <= 0.3


def test_hold_takes_up_a_buoyancy_error() -> None:
    # Held at 15 m; the real buoyancy is 8 N or 0 N where the model says 4 N.
    for b in (8.0, 0.0):
        tr = fly(200.0, lambda t: (15.0, 0.0), buoyancy=lambda t, b=b: b, z0=15.0)
        err = [abs(z - 15.0) for t, z, *_ in tr if t >= 60.0]
        assert p95(err) <= 0.1  # measured 0.009-0.010 m
    tr = fly(100.0, lambda t: (15.0, 0.0), z0=15.0)
    # Holding against the 4 N buoyancy: 2 N per thruster = 23.6 % pushing down.
    cmds = [c for t, _, _, c, _ in tr if t >= 30.0]
    assert sum(cmds) / len(cmds) == pytest.approx(23.6, abs=1.5)


def test_ramp_is_tracked() -> None:
    tr = fly(200.0, ramp, z0=5.0)
    err = [abs(z - ramp(t)[0]) for t, z, *_ in tr if 40.0 <= t < 200.0]
    assert p95(err) <= 0.1  # measured 0.018 m: the ramp's rate is fed forward


def test_saturation_then_recovery_without_windup() -> None:
    # 100 N of buoyancy (over the 72 N of thrust) for 60 s: it rises to the surface with
    # the command saturated; then 4 N again: back to 10 m without winding up.
    tr = fly(220.0, lambda t: (10.0, 0.0), buoyancy=lambda t: 100.0 if 20 <= t < 80 else 4.0,
             z0=10.0)
    during = [r for r in tr if 40.0 <= r[0] < 80.0]
    assert all(r[4] for r in during) and all(r[3] == 100.0 for r in during)
    assert min(r[1] for r in during) < 1.0
    after = [r[1] for r in tr if r[0] >= 80.0]
    assert max(after) <= 10.4  # a full-thrust dive back, no wound-up integrator (10.24)
    assert all(abs(z - 10.0) <= 0.3 for t, z, *_ in tr if t >= 160.0)


def test_bad_dt_refused() -> None:
    ctl = DepthControl(DepthControlGains(), MODEL)
    with pytest.raises(ValueError, match="dt must be positive"):
        ctl.step(0.0, 5.0, 0.0, 0.0)
