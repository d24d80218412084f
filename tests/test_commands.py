"""The operator's commands to the role cores (medusa_onboard/roles/commands.py), per command
and mode: what is accepted, what is refused and why, and what reaches the thrusters.

The follower is driven by test_follower's :class:`Shell` (real codecs, 10 Hz ticks); the
leader on a straight east-going path with a sample every tick. Times in s, d in m,
thruster commands in %.
"""

from __future__ import annotations

import math

import pytest
from test_follower import Shell, both_ranges
from test_modes import SCENES

from medusa_onboard.acoustics.messages import AcousticCodec, RangePing
from medusa_onboard.guidance.paths import Arc, Line, Path
from medusa_onboard.roles.commands import Command
from medusa_onboard.roles.core_io import NavSample
from medusa_onboard.roles.follower import Follower
from medusa_onboard.roles.follower_config import FollowerConfig
from medusa_onboard.roles.leader import Leader, LeaderCoreConfig
from medusa_onboard.roles.leader_modes import HOLD_COMMANDED, LeaderMode
from medusa_onboard.roles.modes import (
    MODE_CODES,
    FollowerModeConfig,
    FollowerModes,
    Mode,
    ModeInputs,
)

D = 13.0


def ranging(r: float = 20.0, **cfg: object) -> tuple[Shell, float]:
    """A follower with both leaders ranged at ``r`` (eps = r - 13 m > 0: the law asks for
    speed): acquiring, law running."""
    sh = Shell.of(**cfg)
    t = both_ranges(sh, r, r)
    sh.run_until(t)
    return sh, t


def thrust(sh: Shell, t: float) -> tuple[float, float]:
    out = sh.outputs[round(t * 10) / 10.0]
    return out.cmd_port, out.cmd_stbd


# --- follower -------------------------------------------------------------------------


def test_follower_disarm_zeroes_the_thrusters_whatever_the_mode_and_arm_restores_them() -> None:
    sh, t = ranging()
    assert sh.follower.modes.mode is Mode.ACQUIRING and thrust(sh, t) != (0.0, 0.0)
    res = sh.follower.command(t, Command.DISARM)
    assert res.accepted and "disarmed" in res.reason
    sh.run_until(t + 1.0)
    assert thrust(sh, t + 1.0) == (0.0, 0.0)
    assert sh.follower.modes.mode is Mode.ACQUIRING  # the mode is not the arming
    assert sh.follower.command(t + 1.0, Command.DISARM).reason == "already disarmed"
    assert sh.follower.command(t + 1.0, Command.ARM).accepted
    sh.run_until(t + 2.0)
    assert thrust(sh, t + 2.0) != (0.0, 0.0)


def test_follower_hold_stops_the_thrusters_keeps_ranging_and_resume_recovers() -> None:
    sh, t = ranging()
    f = sh.follower
    res = f.command(t, Command.HOLD)
    assert res.accepted
    assert f.modes.mode is Mode.HOLD
    assert f.command(t, Command.HOLD).reason == "already in hold"  # a retry changes nothing
    n_pings = len(sh.pings)
    sh.run_until(t + 10.0)
    assert all(thrust(sh, t + k / 10.0) == (0.0, 0.0) for k in range(1, 100))
    assert len(sh.pings) >= n_pings + 4  # ranging goes on (one ping per 2 s slot)
    assert sh.pings[-1].msg.status == MODE_CODES[Mode.HOLD] == 8  # the leaders hear it
    assert f.modes.mode is Mode.HOLD  # no automatic way out, whatever the ranges do
    res = f.command(t + 10.0, Command.RESUME)
    assert res.accepted and f.modes.mode is Mode.RECOVERING
    trs = [(tr.old, tr.new, tr.reason) for tr in f.drain_transitions()]
    assert (Mode.ACQUIRING, Mode.HOLD, "hold commanded") in trs
    assert (Mode.HOLD, Mode.RECOVERING, "resume commanded") in trs


def test_follower_resume_without_hold_is_refused() -> None:
    sh, t = ranging()
    res = sh.follower.command(t, Command.RESUME)
    assert not res.accepted and "not in hold" in res.reason


def test_hold_before_any_range_resumes_to_waiting() -> None:
    modes = FollowerModes(FollowerModeConfig())
    modes.hold(1.0, "hold commanded")
    tr = modes.resume(2.0, "resume commanded")
    assert tr is not None and tr.new is Mode.WAITING


def test_follower_abort_is_terminal_only_disarm_is_accepted_after_it() -> None:
    sh, t = ranging()
    f = sh.follower
    assert f.command(t, Command.ABORT).accepted
    assert f.modes.mode is Mode.ABORT
    for cmd in (Command.RESUME, Command.HOLD, Command.ARM, Command.START, Command.SET_D):
        res = f.command(t, cmd, 10.0)
        assert not res.accepted and not res.retry and "aborted" in res.reason, cmd
    assert f.command(t, Command.DISARM).accepted
    sh.run_until(t + 3.0)
    assert thrust(sh, t + 3.0) == (0.0, 0.0) and f.modes.mode is Mode.ABORT


def test_start_on_command_keeps_waiting_until_start_then_leaves_at_the_next_range() -> None:
    sh = Shell.of(start_on_command=True)
    t = both_ranges(sh, D, D)
    sh.run_until(t + 1.0)
    f = sh.follower
    assert f.modes.mode is Mode.WAITING and thrust(sh, t + 1.0) == (0.0, 0.0)
    assert f.command(t + 1.0, Command.START).accepted
    res = f.command(t + 1.0, Command.START)
    assert not res.accepted and res.retry  # TEMPORARILY_REJECTED: already running
    sh.run_until(t + 1.1)
    assert f.modes.mode is Mode.ACQUIRING


def test_start_without_start_on_command_is_refused_for_now() -> None:
    sh, t = ranging()
    res = sh.follower.command(t, Command.START)
    assert not res.accepted and res.retry and "already started" in res.reason


def test_set_d_changes_the_laws_side_at_once_and_out_of_bounds_changes_nothing() -> None:
    sh, t = ranging(D)
    f = sh.follower
    assert f.command(t, Command.SET_D, 10.0).accepted
    assert f.cfg.d == f.formation.d == 10.0
    sh.run_until(t + 0.1)
    assert f.estimates(t + 0.1)["eps_hat"] == pytest.approx(D - 10.0, abs=0.05)
    for bad in (0.0, -3.0, math.nan):
        res = f.command(t, Command.SET_D, bad)
        assert not res.accepted and not res.retry and "d = " in res.reason
        assert f.cfg.d == f.formation.d == 10.0


def test_set_d_moves_the_joint_estimators_leaders_and_goal() -> None:
    cfg = FollowerConfig(estimator="joint", speed_prior=0.5)
    f = Follower(cfg)
    joint = f.estimate.joint
    assert joint.goal == pytest.approx((-math.sqrt(3) / 2 * D, 0.0))
    assert f.command(0.0, Command.SET_D, 20.0).accepted
    assert joint.d == 20.0
    assert joint.goal == pytest.approx((-math.sqrt(3) / 2 * 20.0, 0.0))
    assert joint._leader[2].anchor == (0.0, -10.0) and joint._leader[3].anchor == (0.0, 10.0)


def test_position_estimate_from_two_ranges_is_the_point_behind_the_leaders() -> None:
    sh, t = ranging(D)
    qx, qy, sd = sh.follower.position_estimate(t)
    assert qx == pytest.approx(-math.sqrt(3) / 2 * D, abs=1e-6) and qy == pytest.approx(0.0)
    # the sigma from the two range filters' variances (one range each so far)
    f2, f3 = (sh.follower.estimate.range_filters[i] for i in (2, 3))
    assert math.isfinite(sd) and sd > max(f2.std(t), f3.std(t))


def test_the_follower_in_hold_makes_the_leaders_pause() -> None:
    leader, step = straight_leader()
    step(1.0)
    ping = AcousticCodec(1, known_systems=(2,)).encode(
        RangePing(src=1, target=3, seq=1, status=MODE_CODES[Mode.HOLD]))
    t = 1.0
    while t < 17.0:
        leader.on_packet(t, t, ping)
        t = step(t + 2.0)
    assert leader.modes.mode is LeaderMode.PAUSED
    assert "follower reports hold" in leader.drain_transitions()[-1].reason


@pytest.mark.parametrize("mode", list(SCENES), ids=lambda m: m.value)
def test_hold_from_every_mode_and_resume_to_recovering(mode: Mode) -> None:
    """Every mode but abort holds; resume goes to recovering (waiting when no range was
    used yet); ranges and errors then take their course from recovering."""
    sc = SCENES[mode]()
    assert sc.mode is mode
    tr = sc.modes.hold(130.0, "hold commanded")
    assert tr is not None and (tr.old, tr.new) == (mode, Mode.HOLD)
    assert sc.run(150.0, 2, 3) == [] and sc.mode is Mode.HOLD  # ranges: still held
    tr = sc.modes.resume(150.0, "resume commanded")
    assert tr is not None and tr.new is (Mode.WAITING if mode is Mode.WAITING
                                         else Mode.RECOVERING)
    sc.eps = sc.delta = 0.0
    if mode is not Mode.WAITING:  # both heard, errors 0: in formation after in_formation_hold
        trs = sc.run(175.0, 2, 3)
        assert [(tr.old, tr.new) for tr in trs] == [(Mode.RECOVERING, Mode.IN_FORMATION)]
        assert trs[0].t == pytest.approx(170.1)


def test_abort_from_hold_and_no_hold_after_abort() -> None:
    modes = FollowerModes(FollowerModeConfig())
    modes.hold(1.0, "hold commanded")
    assert modes.abort(2.0, "abort commanded").old is Mode.HOLD
    assert modes.hold(3.0, "hold commanded") is None and modes.resume(3.0, "r") is None
    assert modes.mode is Mode.ABORT


def test_follower_modes_hold_is_left_only_by_resume() -> None:
    modes = FollowerModes(FollowerModeConfig(lost_after=5.0))
    modes.update(0.0, ModeInputs({2: 0.0, 3: 0.0}, None, 0.0, 0.0))
    modes.hold(1.0, "hold commanded")
    for t in (2.0, 50.0, 500.0):  # no range for ever: still hold, never lost
        assert modes.update(t, ModeInputs({2: t, 3: t}, None, math.nan, math.nan)) is None
    assert modes.mode is Mode.HOLD


# --- leader ---------------------------------------------------------------------------


def straight_leader(**cfg: object):
    """Leader 2 (port, -d/2) on an east-going 400 m centre line, sampled every 0.1 s at
    rest on its path; returns it and ``step(t_end)`` (ticks up to t_end, returns it)."""
    centre = Path([Line((0.0, 0.0), (0.0, 400.0))])
    leader = Leader(LeaderCoreConfig(**cfg), 2, centre, -D / 2, 0.5, neighbours=(3,))
    state = {"t": 0.0}

    def step(t_end: float) -> float:
        while state["t"] <= t_end + 1e-9:
            t = state["t"]
            leader.on_sensors(NavSample(t, math.pi / 2, 0.0, 0.0, x=D / 2, y=20.0))
            leader.last = leader.tick(t)
            state["t"] = round(t + 0.1, 6)
        return t_end

    return leader, step


def test_leader_hold_pauses_on_the_path_until_resume_whatever_the_follower_says() -> None:
    leader, step = straight_leader()
    step(1.0)
    assert leader.modes.mode is LeaderMode.FOLLOWING and leader.u_ref > 0
    res = leader.command(1.0, Command.HOLD)
    assert res.accepted
    assert leader.modes.mode is LeaderMode.PAUSED
    assert leader.drain_transitions()[-1].reason == HOLD_COMMANDED
    ping = AcousticCodec(1, known_systems=(2,)).encode(
        RangePing(src=1, target=2, seq=1, status=MODE_CODES[Mode.IN_FORMATION]))
    leader.on_packet(1.05, 1.05, ping)  # the follower is fine: the hold still holds
    step(5.0)
    assert leader.modes.mode is LeaderMode.PAUSED and leader.u_ref == 0.0
    assert leader.coordinator.v_d == 0.0
    assert leader.command(5.0, Command.RESUME).accepted
    assert leader.modes.mode is LeaderMode.FOLLOWING
    step(6.0)
    assert leader.u_ref > 0 and leader.modes.mode is LeaderMode.FOLLOWING
    res = leader.command(6.0, Command.RESUME)
    assert not res.accepted and "no hold" in res.reason


def test_leader_abort_is_terminal_and_stops_the_thrusters() -> None:
    leader, step = straight_leader()
    step(1.0)
    assert leader.command(1.0, Command.ABORT).accepted
    assert leader.modes.mode is LeaderMode.ABORT
    step(3.0)
    assert (leader.last.cmd_port, leader.last.cmd_stbd) == (0.0, 0.0) and not leader.last.radio
    for cmd in (Command.RESUME, Command.HOLD, Command.ARM, Command.START):
        assert not leader.command(3.0, cmd).accepted, cmd
    assert leader.command(3.0, Command.DISARM).accepted


def test_leader_disarm_zeroes_the_thrusters_and_keeps_the_mode() -> None:
    leader, step = straight_leader()
    step(1.0)
    assert leader.last.cmd_port != 0.0
    assert leader.command(1.0, Command.DISARM).accepted
    step(2.0)
    assert (leader.last.cmd_port, leader.last.cmd_stbd) == (0.0, 0.0)
    assert leader.modes.mode is LeaderMode.FOLLOWING
    assert leader.command(2.0, Command.ARM).accepted
    step(3.0)
    assert leader.last.cmd_port != 0.0


def test_leader_start_on_command_waits_with_a_fix_until_start() -> None:
    leader, step = straight_leader(start_on_command=True)
    step(2.0)
    assert leader.modes.mode is LeaderMode.WAITING
    assert (leader.last.cmd_port, leader.last.cmd_stbd) == (0.0, 0.0)
    assert leader.command(2.0, Command.START).accepted
    step(2.5)
    assert leader.modes.mode is LeaderMode.FOLLOWING and leader.last.cmd_port != 0.0
    res = leader.command(2.5, Command.START)
    assert not res.accepted and res.retry


def test_leader_set_d_moves_its_path_offset_at_once() -> None:
    leader, step = straight_leader()
    step(1.0)
    g0 = leader.follower_pf.gamma
    assert leader.command(1.0, Command.SET_D, 20.0).accepted
    assert leader.path.lateral == -10.0
    assert leader.follower_pf.gamma == pytest.approx(g0)  # the same point along the path
    step(1.5)
    assert leader.cross_track == pytest.approx(3.5, abs=0.1)  # 3.5 m to starboard of it
    for bad in (0.0, -1.0, math.nan, math.inf):
        assert not leader.command(1.5, Command.SET_D, bad).accepted
    assert leader.path.lateral == -10.0


def test_leader_set_d_refused_when_a_turn_is_too_tight_for_the_offset() -> None:
    centre = Path([Line((0.0, 0.0), (0.0, 50.0)), Arc((-10.0, 50.0), 10.0, 0.0, math.pi)])
    leader = Leader(LeaderCoreConfig(), 3, centre, D / 2, 0.5, neighbours=(2,))
    res = leader.command(0.0, Command.SET_D, 25.0)  # +12.5 m on a 10 m turn to starboard
    assert not res.accepted and "d = 25" in res.reason
    assert leader.path.lateral == D / 2


def test_position_ned_is_the_midpoint_plus_the_rotated_formation_frame_position() -> None:
    """formation_midpoint + R(psi_f_hat) q, x along the heading, y to starboard (NED)."""
    sh, t = ranging(D)
    f = sh.follower
    f.formation_midpoint = lambda t: (100.0, 50.0)  # type: ignore[method-assign]
    f.psi_f_hat = math.pi / 2  # heading east: x -> east, y (starboard) -> south
    qx, qy, _ = f.position_estimate(t)
    x, y, _ = f.position_ned(t)
    assert (x, y) == pytest.approx((100.0 - qy, 50.0 + qx))


def test_disarmed_the_speed_integrator_is_frozen() -> None:
    sh, t = ranging()  # eps = 7 m: xi grows while the law runs
    f = sh.follower
    f.command(t, Command.DISARM)
    xi = f.formation.xi
    sh.run_until(t + 10.0)
    assert f.formation.xi == xi
    f.command(t + 10.0, Command.ARM)
    sh.run_until(t + 11.0)
    assert f.formation.xi > xi
