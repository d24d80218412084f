"""The depth supervisor, rule by rule, in closed loop: the real depth controller on the
simulated heave (benchmarks/depth_control.py's HeaveWorld), 10 Hz, the depth read with 2 cm
of noise unless a test breaks the sensor."""

from __future__ import annotations

import random
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from medusa_onboard.control.depth_checks import DepthLimits
from medusa_onboard.control.depth_control import DepthControl, DepthControlGains
from medusa_onboard.control.depth_supervisor import (
    DepthState,
    DepthSupervisor,
    DepthSupervisorConfig,
)
from medusa_onboard.control.vehicle_model import VehicleModel
from medusa_onboard.guidance.depth_plan import DepthPlanConfig

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from depth_control import HeaveWorld  # noqa: E402

MODEL = VehicleModel()
TICK = 0.1
DIVE = DepthPlanConfig(plan=[{"at": 0, "depth": 5}, {"at": 100, "depth": 15}])

Sensor = Callable[[float, float], float | None]
_RNG = random.Random(5)


def noisy(z: float) -> float:
    """A live pressure sensor's reading: 2 cm of noise (a frozen one is a fault itself)."""
    return z + _RNG.gauss(0.0, 0.02)


class Run:
    """Follower side of the depth loop: supervisor -> controller -> heave, one tick at a time."""

    def __init__(self, plan: DepthPlanConfig | None = DIVE, sensor: Sensor | None = None,
                 limits: DepthLimits | None = None, **cfg: object) -> None:
        self.world = HeaveWorld()
        self.ctl = DepthControl(DepthControlGains(), MODEL)
        self.sup = DepthSupervisor(DepthSupervisorConfig(**cfg), limits or DepthLimits(),
                                   MODEL, plan)
        rng = random.Random(3)
        self.sensor = sensor or (lambda t, z: z + rng.gauss(0.0, 0.02))
        self.cmd = 0.0
        self.t = 0.0
        self.reasons: list[tuple[float, str, str]] = []  # (t, state, reason)
        self.last = None

    def run(self, seconds: float, mode: str = "in_formation", acquired: bool = True,
            lost: float = 0.0, end: bool = False, paused: bool = False) -> Run:
        for _ in range(round(seconds / TICK)):
            z = self.sensor(self.t, self.world.z)
            c = self.sup.update(self.t, mode, acquired, lost, z, end, paused, self.ctl)
            if not c.fly:
                self.ctl.reset()
                self.cmd = 0.0
            elif z is not None:
                self.cmd = self.ctl.step(TICK, c.depth_ref, c.rate_ref, z)
            if c.reason is not None:
                self.reasons.append((self.t, c.state.value, c.reason))
            self.last = c
            self.world.advance(TICK, self.cmd)
            self.t += TICK
            if mode == "lost":
                lost += TICK
        return self

    @property
    def z(self) -> float:
        return self.world.z


def test_no_plan_is_a_surface_vehicle() -> None:
    r = Run(plan=None).run(30.0)
    assert r.reasons == [] and not r.last.fly and r.cmd == 0.0 and r.z == 0.0
    for plan in (DepthPlanConfig(), DepthPlanConfig(plan=[{"at": 0, "depth": "surface"}])):
        r = Run(plan=plan, sensor=lambda t, z: None).run(30.0)  # no sensor needed either
        assert r.reasons == [] and r.last.state is DepthState.SURFACE and not r.last.fly


def test_dive_only_after_the_formation_is_acquired() -> None:
    r = Run().run(30.0, mode="acquiring", acquired=False)
    assert r.last.state is DepthState.SURFACE and not r.last.fly and r.reasons == []
    r.run(60.0, mode="in_formation")
    assert r.reasons[0][1:] == ("dive", "formation acquired: dive")
    assert r.z == pytest.approx(5.0, abs=0.3) and r.sup.t_plan == pytest.approx(59.9)
    r.run(100.0)  # the plan's 15 m from plan time 100 s
    assert r.z == pytest.approx(15.0, abs=0.3)


def test_dive_at_start() -> None:
    r = Run(dive_after="start").run(40.0, mode="waiting", acquired=False)
    assert r.reasons[0][2] == "mission start: dive"
    assert r.z == pytest.approx(5.0, abs=0.3)


def test_hold_and_pause_freeze_the_plan_clock() -> None:
    r = Run().run(90.0)
    t_plan = r.sup.t_plan
    r.run(60.0, mode="hold")  # the plan's 15 m would have begun at 100 s
    assert r.sup.t_plan == t_plan and r.z == pytest.approx(5.0, abs=0.3)
    assert r.reasons[-1][1:] == ("hold", "hold: depth held, plan clock frozen")
    r.run(30.0, paused=True)  # from a hold into a pause: still held, no new reason
    assert r.sup.t_plan == t_plan and r.reasons[-1][0] < 120.0
    r.run(5.0)
    assert r.reasons[-1][1:] == ("dive", "in_formation: plan clock runs")
    r.run(10.0, mode="degraded", paused=True)  # the degraded hold, or the leaders' pause
    assert r.reasons[-1][1:] == ("hold", "degraded, paused: depth held, plan clock frozen")
    r.run(55.0)
    assert r.sup.t_plan == pytest.approx(t_plan + 60.0 - 2 * TICK)
    assert r.z > 10.0  # the 15 m step has begun


def test_lost_holds_then_ascends_and_dives_again_in_formation() -> None:
    r = Run().run(60.0).run(59.0, mode="lost")
    assert r.last.state is DepthState.HOLD and r.z == pytest.approx(5.0, abs=0.3)
    r.run(40.0, mode="lost", lost=59.0)
    states = [s for _, s, _ in r.reasons]
    assert states[-2:] == ["ascend", "surface"]
    assert r.reasons[-2][2] == "lost for 60 s: controlled ascent"
    assert r.reasons[-1][2] == "at the surface: vertical thrusters off"
    assert not r.last.fly and r.z < 0.5
    r.run(10.0, mode="recovering")
    assert r.last.state is DepthState.SURFACE  # only in formation again
    r.run(40.0, mode="in_formation")
    assert r.reasons[-1][2].startswith("in formation again: the dive resumes at plan time 60 s")
    assert r.z == pytest.approx(5.0, abs=0.3)


@pytest.mark.parametrize("how", ["abort", "end"])
def test_abort_and_end_are_a_final_controlled_ascent(how: str) -> None:
    r = Run().run(60.0)
    if how == "abort":
        r.run(30.0, mode="abort")
    else:
        r.run(30.0, end=True)
    assert r.reasons[-2][1:] == ("ascend", f"{'abort' if how == 'abort' else 'end of the mission'}"
                                 ": controlled ascent")
    assert r.reasons[-1][1] == "surface" and r.z < 0.5
    r.run(60.0)  # in formation again: no dive
    assert r.last.state is DepthState.SURFACE and r.z < 0.5


def test_sensor_lost_turns_the_thrusters_off() -> None:
    r = Run(sensor=lambda t, z: None if t >= 60.0 else noisy(z)).run(61.9)
    assert r.last.state is DepthState.DIVE  # 1.9 s without a reading: the last command
    r.run(0.1)
    assert r.reasons[-1] == pytest.approx((61.9, "float_up", "depth sensor lost: no valid "
                                           "reading for 2.0 s: vertical thrusters off, "
                                           "rising on the buoyancy"))
    z = r.z
    r.run(60.0)
    assert r.cmd == 0.0 and r.z < z - 3.0  # it rises on its 4 N (0.065 m/s)


def test_sensor_stuck_while_commanded_to_move() -> None:
    # The reading sticks near 5 m, still with 1 cm of noise (not frozen); the plan's 15 m
    # step (plan time 100 s) commands a dive: a reading that does not follow is stuck.
    r = Run(sensor=lambda t, z: 5.0 + _RNG.gauss(0.0, 0.01) if t >= 60.0 else noisy(z))
    r.run(100.0)
    assert r.last.state is DepthState.DIVE  # holding 5 m: a still reading is no fault
    r.run(20.0)
    t, state, reason = r.reasons[-1]
    assert state == "float_up" and reason.startswith("depth sensor stuck: 5.0")
    assert "within 0.05 m" in reason and 105.0 <= t <= 115.0 and r.cmd == 0.0


def test_a_frozen_reading_is_stuck_even_on_a_held_depth() -> None:
    """A reading that does not move at all (within 1 mm for 10 s) while the loop flies:
    no live sensor does that; left alone, the loop's integrator would take the vehicle
    down on it unseen."""
    r = Run(sensor=lambda t, z: 4.97 if t >= 60.0 else noisy(z)).run(80.0)
    t, state, reason = r.reasons[-1]
    assert state == "float_up" and reason.startswith("depth sensor stuck: 4.970 m, within 1 mm")
    assert 69.0 <= t <= 71.0 and r.cmd == 0.0


@pytest.mark.parametrize(
    "bad, text",
    [(lambda t, z: z + 7.0 if t >= 60 else noisy(z), "depth sensor implausible: "),
     (lambda t, z: 150.0 if t >= 60 else noisy(z), " -> 150.00 m in 0.1 s"),
     (lambda t, z: 150.0, "150.00 m is outside 0..100 m (the hull's rated depth)"),
     (lambda t, z: -1.0 if t >= 60 else noisy(z), "-1.00 m is outside 0..100 m"),
     (lambda t, z: float("nan") if t >= 60 else noisy(z), "depth sensor lost")],
)
def test_sensor_implausible(bad: Sensor, text: str) -> None:
    r = Run(sensor=bad).run(63.0)
    assert r.last.state is DepthState.FLOAT_UP and text in r.reasons[-1][2]


def test_thrusters_that_cannot_hold() -> None:
    r = Run().run(110.0)
    r.world.thrust_scale = 0.05  # the vertical thrusters give 5 % of their force
    r.run(60.0)
    t, state, reason = r.reasons[-1]
    assert state == "float_up" and reason.startswith("vertical thrusters cannot hold depth")
    assert "saturated for 20 s" in reason and 130.0 <= t <= 150.0


def test_thrusters_that_cannot_hold_it_up_keep_pushing_up() -> None:
    r = Run().run(150.0)
    r.world.buoyancy = -80.0  # 80 N down: over the 72 N the thrusters push up
    r.run(40.0)
    t, state, reason = r.reasons[-1]
    assert state == "ascend" and reason.startswith("vertical thrusters cannot hold depth: "
                                                   "error -")
    assert reason.endswith(": controlled ascent") and r.cmd == -100.0
    r.world.buoyancy = 4.0
    r.run(80.0)
    assert r.reasons[-1][1] == "surface" and r.z < 0.5


def test_depth_limit_holds_above_then_ascends_when_passed() -> None:
    lim = DepthLimits(max_depth=10.0)
    r = Run(limits=lim).run(200.0)  # the plan's 15 m: held at 10 - 1 m
    assert r.last.depth_ref == 9.0 and r.z == pytest.approx(9.0, abs=0.3)
    r.world.buoyancy = -60.0  # pulled down: more than the thrusters push up at w_max
    r.run(20.0)
    assert r.reasons[-1][1] == "ascend"
    assert r.reasons[-1][2].startswith("depth 10.0") and "beyond the limit 10 m" in r.reasons[-1][2]
    r.world.buoyancy = 4.0
    r.run(60.0)
    assert r.reasons[-1][1] == "surface" and r.z < 0.5


def test_plan_at_the_surface_turns_the_thrusters_off() -> None:
    plan = DepthPlanConfig(plan=[{"at": 0, "depth": 5}, {"at": 60, "depth": "surface"},
                                 {"at": 120, "depth": 5}])
    r = Run(plan=plan).run(110.0)
    assert r.reasons[-1][2] == "plan at the surface: vertical thrusters off"
    assert not r.last.fly and r.z < 0.5
    r.run(40.0)
    assert r.reasons[-1][2] == "plan below the surface: depth 5.0 m" and r.last.fly


def test_no_reading_before_the_dive_means_no_dive() -> None:
    r = Run(sensor=lambda t, z: None).run(30.0, mode="acquiring", acquired=False)
    assert r.reasons == [(pytest.approx(2.0), "float_up", "depth sensor lost: no valid reading "
                          "for 2.0 s: vertical thrusters off, rising on the buoyancy")]
    r.run(60.0)  # in formation: it stays at the surface
    assert r.last.state is DepthState.FLOAT_UP and r.z == 0.0 and r.cmd == 0.0


def test_modes_are_the_followers() -> None:
    from medusa_onboard.control.depth_supervisor import FOLLOWING
    from medusa_onboard.roles.modes import Mode

    values = {m.value for m in Mode}
    assert FOLLOWING.issubset(values)
    assert {"lost", "abort", "in_formation", "waiting"}.issubset(values)
    r = Run()
    c = r.sup.update(0.0, Mode.IN_FORMATION, True, 0.0, 0.0)  # the enum itself is taken too
    assert c.state is DepthState.DIVE and c.reason == "formation acquired: dive"


def test_the_dive_profile_through_the_supervisor() -> None:
    # surface -> 5 -> 15 -> 5 -> surface on the plan clock, then the end of the mission.
    plan = DepthPlanConfig(plan=[{"at": 0, "depth": 5}, {"at": 100, "depth": 15},
                                 {"at": 200, "depth": 5}, {"at": 300, "depth": "surface"}])
    r = Run(plan=plan).run(10.0, mode="acquiring", acquired=False)
    depths = []
    for _ in range(40):
        r.run(10.0)
        depths.append(r.z)
    # 10 s before each next step the vehicle is at the plan's depth (plan time = t - 10 s).
    for k, want in ((9, 5.0), (19, 15.0), (29, 5.0), (39, 0.0)):
        assert depths[k - 1] == pytest.approx(want, abs=0.3), k
    r.run(5.0, end=True)
    assert [(s, why) for _, s, why in r.reasons] == [
        ("dive", "formation acquired: dive"),
        ("dive", "plan at the surface: vertical thrusters off"),
        ("surface", "end of the mission: at the surface: vertical thrusters off"),
    ]
