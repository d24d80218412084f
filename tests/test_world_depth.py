"""The world under water: the follower's depth state stepped with its vertical command,
the pressure-depth sensor (noise, offset, rate, its own stream), the depth and
vertical-thruster faults, transducer depths in the channel, and the truth tables."""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest
from conftest import MISSIONS

from medusa_onboard.common.config import ConfigError
from medusa_onboard.guidance.paths import path_from_config
from sitl.mission import LoadedMission, load_mission
from sitl.simulate import Simulation, simulate_mission
from sitl.world import TRUTH_COLUMNS, World, start_poses

FOLLOWER, LEADERS = 1, (2, 3)  # the one-follower mission's

PAPER = MISSIONS / "paper_lawnmower.toml"
HOLD = 23.57  # % on both vertical thrusters: about the 2 N each that cancels the buoyancy


def _world(overrides: dict | None = None) -> tuple[World, LoadedMission]:
    lm = load_mission(PAPER, seed=5, overrides=overrides)
    centre = path_from_config(lm.mission.path)
    return World(lm.mission, start_poses(lm, centre), centre), lm


def _depths(w: World, seconds: float, cmd_vert: float = 0.0,
            truth: list[float] | None = None) -> list[float | None]:
    """Step the world ``seconds`` with the follower's vertical command; the follower's
    depth reading once per sensor period (the true depths then appended to ``truth``)."""
    m = w.mission
    n_frame = round(1.0 / (m.sensors.rate * m.dt))
    out = []
    for _ in range(round(seconds * m.sensors.rate)):
        out.append(w.sense(FOLLOWER).depth)
        if truth is not None:
            truth.append(w.heave.z)
        w.cmds[FOLLOWER] = (0.0, 0.0, cmd_vert)
        for _ in range(n_frame):
            w.step()
    return out


def test_the_follower_dives_on_its_vertical_command_and_truth_has_z1():
    w, _ = _world()
    assert w.heave.z == 0.0 and TRUTH_COLUMNS[-1] == "z1"
    _depths(w, 30.0, cmd_vert=100.0)
    assert w.heave.z > 5.0
    assert w.truth_row()[-1] == w.heave.z
    assert len(w.truth_row()) == len(TRUTH_COLUMNS)
    assert all(w.sense(i).depth is None for i in LEADERS)


def test_start_depth_puts_the_follower_under_water_from_the_start():
    w, _ = _world({"follower": {"start_depth": 8.0}})
    assert w.heave.z == 8.0
    z = _depths(w, 5.0, cmd_vert=HOLD)
    assert statistics.fmean(d for d in z if d is not None) == pytest.approx(8.0, abs=0.05)


def test_sensor_noise_offset_and_rate():
    w, _ = _world({"sensors": {"depth_sigma": 0.05, "depth_offset": 0.3, "depth_rate": 2.0},
                   "follower": {"start_depth": 10.0}})
    z = _depths(w, 100.0, cmd_vert=HOLD)
    # 2 Hz readings held over 5 sensor periods of 0.1 s: runs of 5 equal values
    runs = [z[k:k + 5] for k in range(0, len(z), 5)]
    assert all(len(set(r)) == 1 for r in runs)
    readings = [r[0] for r in runs][10:]  # past the thruster's start-up transient
    err = [d - 10.0 for d in readings]
    assert statistics.fmean(err) == pytest.approx(0.3 - 0.04, abs=0.03)  # offset minus 4 cm risen
    assert statistics.stdev(err) == pytest.approx(0.05, rel=0.2)


def test_depth_noise_has_its_own_stream_other_sensors_are_unchanged():
    quiet, _ = _world({"sensors": {"depth_sigma": 0.0}})
    noisy, _ = _world({"sensors": {"depth_sigma": 0.5, "depth_rate": 5.0}})
    for _ in range(50):
        for i in (FOLLOWER, *LEADERS):
            a, b = quiet.sense(i), noisy.sense(i)
            assert (a.heading, a.yaw_rate, a.surge, a.x, a.y) == (
                b.heading, b.yaw_rate, b.surge, b.x, b.y)
        quiet.step()
        noisy.step()
    assert quiet.sense(FOLLOWER).depth == 0.0


def test_depth_faults_stuck_offset_lost():
    faults = [
        {"kind": "depth_stuck", "target": 1, "start": 10.0, "end": 20.0},
        {"kind": "depth_offset", "target": 1, "start": 30.0, "end": 40.0, "value": 2.5},
        {"kind": "depth_lost", "target": 1, "start": 50.0, "end": 60.0},
    ]
    w, _ = _world({"faults": faults, "sensors": {"depth_sigma": 0.0}})
    true_z: list[float] = []
    z = _depths(w, 70.0, cmd_vert=60.0, truth=true_z)  # diving all along
    t = [k * 0.1 for k in range(len(z))]

    def at(t0: float, t1: float, zs: list = z) -> list:
        return [d for tk, d in zip(t, zs, strict=True) if t0 <= tk < t1 - 1e-9]

    assert at(0.0, 10.0) == at(0.0, 10.0, true_z)  # no noise, no fault: the true depth
    stuck = at(10.0, 20.0)
    assert len(set(stuck)) == 1 and stuck[0] == at(9.9, 10.0)[0]
    assert at(20.0, 20.1)[0] > stuck[0] + 0.5  # moving again after the fault
    assert np.allclose(np.subtract(at(30.0, 40.0), at(30.0, 40.0, true_z)), 2.5)
    assert at(20.0, 30.0) == at(20.0, 30.0, true_z)
    assert at(40.0, 50.0) == at(40.0, 50.0, true_z)
    assert set(at(50.0, 60.0)) == {None}
    assert at(60.0, 70.0) == at(60.0, 70.0, true_z)


def test_a_dead_vertical_thruster_lets_it_rise():
    faults = [{"kind": "vertical_thruster", "target": 1, "start": 5.0, "value": 0.0}]
    w, _ = _world({"faults": faults, "follower": {"start_depth": 10.0}})
    _depths(w, 5.0, cmd_vert=HOLD)
    z5 = w.heave.z
    _depths(w, 30.0, cmd_vert=HOLD)
    assert w.heave.z < z5 - 1.5  # rising at about 0.065 m/s


@pytest.mark.parametrize("fault, reason", [
    ({"kind": "depth_lost", "target": 2, "start": 1.0}, "targets the follower"),
    ({"kind": "depth_offset", "target": 1, "start": 1.0}, "value is required"),
    ({"kind": "vertical_thruster", "target": 1, "start": 1.0, "value": 1.5}, "0..1"),
    ({"kind": "depth_stuck", "target": 1, "start": 1.0, "value": 1.0}, "value is only for"),
])
def test_bad_depth_faults_are_refused_with_the_reason(fault, reason):
    with pytest.raises(ConfigError, match=reason):
        load_mission(PAPER, overrides={"faults": [fault]})


def test_transducer_depths_go_to_the_channel():
    w, _ = _world({"transducers": {"leaders": 1.5, "follower": 0.4},
                   "follower": {"start_depth": 6.0}})
    pos = w.positions()
    assert pos[FOLLOWER][2] == 6.4 and pos[2][2] == 1.5 and pos[3][2] == 1.5
    plain, _ = _world()
    assert {p[2] for p in plain.positions().values()} == {0.0}


def test_simulate_with_every_depth_fault_runs_and_changes_nothing_the_core_does_not_read():
    """The follower's core does not dive yet (cmd_vert 0): depth faults must run in
    simulate, leave the horizontal run bit-identical, and the truth depth at the surface."""
    short = {"duration": 80.0, "settle_time": 40.0}
    faults = [
        {"kind": "depth_stuck", "target": 1, "start": 5.0, "end": 10.0},
        {"kind": "depth_offset", "target": 1, "start": 10.0, "value": -1.0},
        {"kind": "depth_lost", "target": 1, "start": 20.0, "end": 30.0},
        {"kind": "vertical_thruster", "target": 1, "start": 30.0, "value": 0.2},
    ]
    a = Simulation(load_mission(PAPER, seed=2, overrides=short)).run()
    b = Simulation(load_mission(PAPER, seed=2, overrides={**short, "faults": faults})).run()
    assert np.array_equal(a.truth, b.truth) and np.array_equal(a.ranges, b.ranges)
    assert (b.truth["z1"] == 0.0).all()


def test_ranges_get_slant_and_horizontal_truth():
    r = simulate_mission(str(PAPER), seed=2, overrides={
        "duration": 60.0, "settle_time": 30.0, "follower": {"start_depth": 0.0},
        "transducers": {"leaders": 3.0, "follower": 0.5},
        "channel": {"range_sigma": 0.0, "outlier_prob": 0.0}})
    rg = r.ranges
    assert len(rg) > 5
    h, s = rg["true_horizontal"], rg["true_range"]
    assert np.allclose(s, np.hypot(h, 2.5))
    # the follower measures the slant range (no noise, no outliers: within 5 cm), not
    # the horizontal distance (2.5 m below: about 2.5^2 / (2 * 14) = 0.22 m longer)
    assert np.abs(rg["range"] - s).max() < 0.05
    assert (rg["range"] - h).min() > 0.15
    assert math.isfinite(float(h.min()))
