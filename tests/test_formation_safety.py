"""Formation safety (issue 16): one leader lost, the proximity guard, clock steps, an
outlier storm, both leaders gone. Pure unit tests for the new transitions and blocks, the
scenario missions in-process (``simulate``), the leader's killed daemon with real processes
(``run``)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import MISSIONS, VEHICLES, free_udp_port, medusa_sitl_argv, short_mission

from medusa_onboard.common.config import ConfigError
from medusa_onboard.roles.clock_steps import SteadyClock
from medusa_onboard.roles.guard import GuardConfig, RangeGuard
from medusa_onboard.roles.leader_modes import LeaderMode, LeaderModeInputs, LeaderModes
from medusa_onboard.roles.modes import (
    MODE_CODES,
    FollowerModeConfig,
    FollowerModes,
    Mode,
    ModeInputs,
)
from sitl.faults import Fault, Faults
from sitl.mission import load_mission
from sitl.multiprocess.tables import read_modes, read_table
from sitl.results.metrics import true_errors, true_ranges
from sitl.simulate import simulate_mission
from sitl.world import TRUTH_COLUMNS

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from fault_scoring import both_paused_at, score_fault  # noqa: E402

D = 13.0
KEEP = max(0.4 * D, 4.0)  # the distance to keep to any vehicle [m]
DEGRADED = MODE_CODES[Mode.DEGRADED]
FOLLOWING = MODE_CODES[Mode.IN_FORMATION]


# ------------------------------------------------------------------ pure: the mode machines
def leader_modes(after: float | None = 10.0) -> LeaderModes:
    m = LeaderModes(True, 15.0, 30.0, pause_after_degraded=after)
    m.update(0.0, LeaderModeInputs(True, False, FOLLOWING, 0.0))
    assert m.mode is LeaderMode.FOLLOWING
    return m


def test_a_leader_votes_after_degraded_reports_and_pauses_with_the_other():
    m = leader_modes()
    assert m.update(100.0, LeaderModeInputs(True, False, DEGRADED, 0.5, True)) is None
    assert not m.vote  # first degraded report
    assert m.update(109.9, LeaderModeInputs(True, False, DEGRADED, 0.5, True)) is None
    tr = m.update(110.0, LeaderModeInputs(True, False, DEGRADED, 0.5, True))
    assert m.vote and tr is not None and tr.new is LeaderMode.PAUSED
    assert tr.reason == ("follower reports degraded (one leader unheard) for 10.0 s "
                         "(both leaders)")
    # the follower hears the lost leader again: another mode on its pings, the pause ends
    tr = m.update(200.0, LeaderModeInputs(True, False, MODE_CODES[Mode.RECOVERING], 0.5, True))
    assert tr is not None and tr.new is LeaderMode.FOLLOWING and not m.vote


def test_a_degraded_vote_alone_stops_nobody_and_none_disables_it():
    m = leader_modes()
    m.update(100.0, LeaderModeInputs(True, False, DEGRADED, 0.5, False))
    m.update(120.0, LeaderModeInputs(True, False, DEGRADED, 0.5, False))
    assert m.vote and m.mode is LeaderMode.FOLLOWING  # the other leader does not vote
    off = leader_modes(None)
    off.update(100.0, LeaderModeInputs(True, False, DEGRADED, 0.5, None))
    off.update(500.0, LeaderModeInputs(True, False, DEGRADED, 0.5, None))
    assert not off.vote and off.mode is LeaderMode.FOLLOWING


def follower_in_degraded() -> FollowerModes:
    """Both leaders heard until 10 s, then leader 3 only: degraded at 50.1 s."""
    m = FollowerModes(FollowerModeConfig(in_formation_hold=0.0), hold_after_degraded=10.0)
    t = 0.0
    while t <= 50.1 + 1e-9:
        ages = {2: 0.5, 3: min(t, 0.5) if t <= 10.0 else t - 10.0}
        m.update(t, ModeInputs(ages, None, 0.0, 0.0))
        t = round(t + 0.1, 1)
    assert m.mode is Mode.DEGRADED and m.time_in_mode(50.1) == pytest.approx(0.0)
    return m


def test_the_follower_holds_once_degraded_long_enough_and_recovers_without_going_lost():
    m = follower_in_degraded()
    assert not m.holding(60.1)
    assert m.holding(60.2)
    # leader 3 heard again at 200 s: leaving degraded from the hold restarts the range
    # ages (as after lost), so neither leader is stale while the estimator restarts
    tr = m.update(200.0, ModeInputs({2: 0.5, 3: 0.2}, None, math.nan, math.nan))
    assert tr is not None and tr.old is Mode.DEGRADED and tr.new is Mode.RECOVERING
    assert not m.holding(200.0)
    for k in range(1, 100):  # the estimator restarted: no range used yet, for 9.9 s
        t = 200.0 + k / 10
        assert m.update(t, ModeInputs({2: None, 3: None}, None, math.nan, math.nan)) is None
    assert m.mode is Mode.RECOVERING


def test_without_a_hold_time_degraded_never_holds():
    m = FollowerModes(FollowerModeConfig())
    assert m.hold_after_degraded is None and not m.holding(1e6)


# ------------------------------------------------------------------ pure: guard and clock
def test_the_guard_trips_on_a_short_measured_range_and_releases_with_hysteresis():
    g = RangeGuard(GuardConfig(), D)
    assert g.trigger == pytest.approx(0.4 * D + 3.0)  # 8.2 m
    g.on_range(2, 10.0, 12.9)
    g.on_range(3, 12.0, 8.3)
    assert g.update(12.5) is None and not g.tripped
    g.on_range(3, 16.0, 8.1)
    assert g.update(16.5) == "guard: range to leader 3 8.1 m under 8.2 m, stop"
    g.on_range(3, 20.0, 9.0)  # above the trigger, within the hysteresis
    assert g.update(20.5) is None and g.tripped
    g.on_range(3, 24.0, 9.3)
    assert g.update(24.5) == "guard released: closest range 9.3 m" and g.trips == 1
    g.on_range(2, 30.0, 3.0)
    assert g.update(41.0) is None  # older than max_age: does not count


def test_the_guard_keeps_4_m_at_least_on_a_small_formation_and_can_be_off():
    assert RangeGuard(GuardConfig(), 5.0).trigger == pytest.approx(7.0)
    g = RangeGuard(GuardConfig(enabled=False), D)
    g.on_range(2, 0.0, 1.0)
    assert g.update(0.5) is None and not g.tripped


@pytest.mark.parametrize("step", [30.0, -30.0])
def test_a_clock_step_is_absorbed_and_time_goes_on(step):
    c = SteadyClock()
    for k in range(10):
        assert c.read(k / 10) == pytest.approx(k / 10)
    assert c.read(1.0 + step) == pytest.approx(1.0)  # one period after the last reading
    assert c.steps == 1 and c.last_step == pytest.approx(step)
    assert c.read(1.1 + step) == pytest.approx(1.1)
    assert c.core(0.9 + step) == pytest.approx(0.9) and c.raw(1.5) == pytest.approx(1.5 + step)


def test_a_short_gap_is_time_and_a_reading_must_be_finite():
    c = SteadyClock()
    c.read(0.0)
    assert c.read(4.0) == 4.0 and c.steps == 0  # a loop that lagged 4 s
    assert c.read(3.5) == 3.5 and c.steps == 0  # a packet stamped a little earlier
    with pytest.raises(ValueError, match="not a finite time"):
        c.read(math.nan)


def test_lost_glides_then_brakes_once_it_moved_lost_travel_max_since_its_last_range():
    """The follower moving at 0.5 m/s (its speed sensor) and both leaders silent after 8 s:
    lost at 68.9 s, coasting for lost_hold_max; then, having moved more than 15 m since
    its last range, the inner loops to speed 0 on its heading: they brake (no forward
    thrust); with 100 m allowed it glides, thrusters off."""
    from test_follower import Shell, ranging_with

    for travel, braking in ((15.0, True), (100.0, False)):
        sh = Shell.of(modes={"lost_travel_max": travel})
        sh.surge = 0.5
        ranging_with(sh, 8.0, {2: 14.0, 3: 16.0})
        ranging_with(sh, 99.9, {})
        e = sh.est(99.9)
        out = sh.outputs[99.9]
        assert e["v_ref"] == 0.0
        if braking:
            assert e["psi_ref"] == sh.heading and out.cmd_port + out.cmd_stbd < 0.0
        else:
            assert math.isnan(e["psi_ref"]) and out.cmd_port == out.cmd_stbd == 0.0


# ------------------------------------------------------------------ the fault schema
def test_clock_offset_may_be_negative_but_not_zero_or_non_finite(tmp_path):
    assert Fault(kind="clock_jump", target=2, start=1.0, clock_offset=-30.0).clock_offset == -30
    for bad in ("0.0", "inf", "nan"):
        p = tmp_path / f"m{bad}.toml"
        p.write_text(f'extends = "{(MISSIONS / "paper_lawnmower.toml").as_posix()}"\n'
                     f'[[faults]]\nkind = "clock_jump"\ntarget = 2\nstart = 1.0\n'
                     f'clock_offset = {bad}\n')
        with pytest.raises(ConfigError) as e:
            load_mission(p)
        assert "faults.0" in str(e.value) and p.name in str(e.value)


def test_link_loss_loses_its_share_of_the_targets_frames_only():
    fs = Faults([Fault(kind="link_loss", target=2, start=10.0, end=20.0, exchange_loss=0.44)])
    assert fs.link_loss(15.0, 2) == pytest.approx(1 - math.sqrt(0.56))
    assert fs.link_loss(15.0, 3) == 0.0 and fs.link_loss(25.0, 2) == 0.0
    with pytest.raises(ValueError, match="needs a target"):
        Fault(kind="link_loss", start=1.0)


def test_a_bursty_link_loses_whole_windows_the_same_in_every_run():
    f = Fault(kind="link_loss", target=2, start=300.0, end=450.0, burst_s=30.0)
    fs = Faults([f])
    lost = [fs.link_loss(300.0 + 30.0 * k + 15.0, 2) for k in range(5)]
    assert lost == [1.0, 1.0, 0.0, 1.0, 0.0]  # the scenario fault_leader_lossy.toml's
    assert fs.link_loss(301.0, 2) == fs.link_loss(329.9, 2) == 1.0  # one window, whole
    share = np.mean([Fault(kind="link_loss", target=3, start=0.0, burst_s=1.0)
                     .window_lost(k + 0.5) for k in range(4000)])
    assert share == pytest.approx(0.44, abs=0.03)


# ------------------------------------------------------------------ scenarios, in-process
def scenario(name: str) -> tuple[np.ndarray, list[tuple]]:
    r = simulate_mission(str(MISSIONS / f"fault_{name}.toml"), seed=1)
    return r.truth, r.modes


def test_one_leader_gone_the_leaders_pause_together_within_60_s_and_nobody_comes_close():
    truth, modes = scenario("leader_gone")
    s = score_fault(truth, modes, 300.0, None)
    assert s["pause_s"] <= 60.0
    assert min(s["closest_2"], s["closest_3"]) >= KEEP
    reasons = {m[1]: m[3] for m in modes if m[2] == "paused"}
    assert reasons[3].startswith("follower reports degraded")  # the one that hears it
    assert reasons[2].startswith("no ping from the follower")  # the deaf one
    t = truth["t"]
    end = t > t[-1] - 120.0
    assert np.abs(truth["u1"][end]).max() < 0.05  # the follower holds, to the end
    assert all(np.abs(truth[f"u{i}"][end]).max() < 0.05 for i in (2, 3))
    assert not [m for m in modes if m[0] > 300.0 and m[1] in (2, 3) and m[2] == "following"]


def test_one_leader_silent_180_s_keeps_3_m_and_everyone_resumes_when_it_returns():
    truth, modes = scenario("leader_silent_180")
    s = score_fault(truth, modes, 300.0, 480.0)
    assert s["during_eps"] <= 3.0 and s["during_delta"] <= 3.0
    assert s["after_eps"] <= 2.0 and s["after_delta"] <= 2.0
    assert s["pause_s"] <= 60.0 and min(s["closest_2"], s["closest_3"]) >= KEEP
    resumed = [m for m in modes if 480.0 <= m[0] <= 500.0 and m[2] == "following"]
    assert {m[1] for m in resumed} == {2, 3}
    assert both_paused_at(modes, 500.0) == math.inf
    end = truth["t"] > truth["t"][-1] - 60.0  # the pause cost the time to the path's end
    assert all(truth[f"u{i}"][end].min() > 0.3 for i in (1, 2, 3))  # all going on


def test_a_bursty_link_to_one_leader_pauses_and_resumes_within_3_m():
    truth, modes = scenario("leader_lossy")
    s = score_fault(truth, modes, 300.0, 450.0)
    assert max(s["during_eps"], s["during_delta"]) <= 3.0
    assert max(s["after_eps"], s["after_delta"]) <= 2.0
    assert min(s["closest_2"], s["closest_3"]) >= KEEP and s["pause_s"] <= 60.0


@pytest.mark.parametrize("sign", ["ahead", "back"])
def test_a_leaders_clock_step_moves_the_formation_by_at_most_3_m(sign):
    truth, modes = scenario(f"clock_jump_{sign}")
    s = score_fault(truth, modes, 300.0, 360.0)
    assert max(s["during_eps"], s["during_delta"]) <= 3.0
    assert max(s["after_eps"], s["after_delta"]) <= 2.0
    steps = [m for m in modes if m[1] == 2 and "clock stepped" in m[3]]
    assert steps and steps[0][3].startswith(
        f"vehicle clock stepped {'+' if sign == 'ahead' else '-'}30.0 s")
    assert not [m for m in modes if m[0] > 300.0 and m[2] == "paused"]


def test_an_outlier_storm_on_both_leaders_costs_under_5_m_and_no_lost():
    truth, modes = scenario("outlier_storm")
    s = score_fault(truth, modes, 300.0, 360.0)
    assert max(s["during_eps"], s["during_delta"], s["after_eps"], s["after_delta"]) <= 5.0
    assert s["lost_n"] == 0


def test_both_leaders_gone_the_follower_moves_at_most_20_m_and_holds():
    truth, modes = scenario("leaders_lost")
    s = score_fault(truth, modes, 300.0, None)
    assert s["moved_m"] <= 20.0
    t = truth["t"]
    end = t > t[-1] - 60.0
    k = int(np.searchsorted(t, 300.0))
    moved = np.hypot(truth["x1"] - truth["x1"][k], truth["y1"] - truth["y1"][k])
    assert moved[end].max() - moved[end].min() < 0.5  # holds


def test_the_guard_stops_the_follower_short_of_a_leader_it_still_hears():
    """No pause (leaders.core.pause_after_degraded off) and leader 2 silent for good. The
    joint estimator keeps the follower's place on leader 3's ranges and its dead reckoning
    (it does not come within the guard's distance of either leader); the paper's per-range
    filters (estimator "ranges") coast on leader 2's stale range and drift: the guard on
    the measured range keeps it apart from leader 3, which it hears (the silent one it
    cannot measure: hence the pause)."""
    off = {"leaders": {"core": {"pause_after_degraded": None}}}
    joint = simulate_mission(str(MISSIONS / "fault_leader_gone.toml"), seed=1, overrides=off)
    after = joint.truth["t"] >= 300.0
    assert min(z[after].min() for z in true_ranges(joint.truth)) >= KEEP + 3.0
    r = simulate_mission(str(MISSIONS / "fault_leader_gone.toml"), seed=1, overrides={
        **off, "follower": {"core": {"estimator": "ranges"}}})
    _, z3 = true_ranges(r.truth)
    after = r.truth["t"] >= 300.0
    assert z3[after].min() >= KEEP
    trips = [m for m in r.modes if m[1] == 1 and m[3].startswith("guard:")]
    assert trips, "the guard never tripped: the test does not test it"


# ------------------------------------------------------------------ real processes (run)
def run_mission(mission: Path, out: Path, port_base: int) -> Path:
    """``medusa-sitl run`` of ``mission`` into ``out`` (exit 0 or 1: criteria aside)."""
    p = subprocess.run([*medusa_sitl_argv(), "run", str(mission), "--out", str(out),
                        "--port-base", str(port_base), "--gcs-port", str(free_udp_port()),
                        "--vehicles", str(VEHICLES), "--no-figures", "--quiet"],
                       capture_output=True, text=True, timeout=170)
    assert p.returncode in (0, 1), p.stdout + p.stderr
    return out


def test_a_leaders_daemon_killed_for_good_in_run_the_other_pauses_and_the_follower_holds(
        mission_file, tmp_path, port_base):
    text = short_mission("leader_kill").replace("leg_length = 60.0", "leg_length = 120.0")
    text = text.replace("duration = 150.0", "duration = 220.0")
    mission = mission_file(text + """
[[faults]]
kind = "kill"
target = 2
start = 60.0
""", extends="paper_lawnmower_improved.toml", name="kill.toml")
    out = run_mission(mission, tmp_path / "run", port_base)
    truth = read_table(out / "truth.csv", TRUTH_COLUMNS)
    modes = read_modes(out / "modes.csv")
    z2, z3 = true_ranges(truth)
    after = truth["t"] >= 60.0
    assert min(z2[after].min(), z3[after].min()) >= KEEP
    paused = [m for m in modes if m[1] == 3 and m[2] == "paused"]
    assert paused and paused[0][0] <= 120.0, modes
    end = truth["t"] > truth["t"][-1] - 30.0
    assert np.abs(truth["u1"][end]).max() < 0.05
    eps, delta = true_errors(truth, D)
    assert np.isfinite(eps).all() and np.isfinite(delta).all()


@pytest.mark.parametrize("offset", [30.0])
def test_a_leaders_clock_step_in_run_is_absorbed_by_its_daemon(
        mission_file, tmp_path, port_base, offset):
    """The same SteadyClock behind the daemon: leader 2's clock steps at 40 s (its sensor,
    acoustic and radio times); its mode log names the step, the formation keeps 2 m. (A
    step back in `run`: tests/test_clock_step_run.py.)"""
    mission = mission_file(short_mission("clock") + f"""
[[faults]]
kind = "clock_jump"
target = 2
start = 40.0
clock_offset = {offset}
""", extends="paper_lawnmower_improved.toml", name="clock.toml")
    out = run_mission(mission, tmp_path / "run", port_base)
    modes = read_modes(out / "modes.csv")
    steps = [m for m in modes if m[1] == 2 and "clock stepped" in m[3]]
    assert steps and steps[0][3].startswith(f"vehicle clock stepped {offset:+.1f} s"), modes
    truth = read_table(out / "truth.csv", TRUTH_COLUMNS)
    eps, delta = true_errors(truth, D)
    after = truth["t"] >= 40.0
    assert max(np.abs(eps[after]).max(), np.abs(delta[after]).max()) <= 2.0
    assert truth["t"][-1] > 115.0
