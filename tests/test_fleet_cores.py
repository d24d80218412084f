"""The fleet in the role cores (issue 19): the law and the start on a slot, set d on a
slot, tdma shared by K followers, the leaders' tracking of every follower and their vote."""

from __future__ import annotations

import math

import pytest

from medusa_onboard.acoustics.messages import AcousticCodec, RangePing
from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.control.formation import (
    FormationController,
    FormationGains,
    SlotTarget,
    formation_errors,
)
from medusa_onboard.estimation.start_fit import StartConfig
from medusa_onboard.estimation.start_motion import lane, start_velocity
from medusa_onboard.guidance.paths import Line, Path
from medusa_onboard.guidance.slots import slot_errors, slot_from_offset
from medusa_onboard.roles.core_io import NavSample
from medusa_onboard.roles.follower import Follower
from medusa_onboard.roles.follower_config import FollowerConfig
from medusa_onboard.roles.leader import Leader, LeaderCoreConfig
from medusa_onboard.roles.leader_modes import LeaderMode
from medusa_onboard.roles.modes import MODE_CODES, Mode

D = 13.0
PORT = slot_from_offset("port", 10.0, -4.5, D)


def test_the_law_errors_are_the_slots_and_the_papers_bit_for_bit():
    target = SlotTarget(PORT.r2, PORT.r3, 10.0)
    for z2, z3 in ((9.1, 14.2), (13.0, 13.0), (20.3, 7.7)):
        e = formation_errors(z2, z3, D, target)
        ref = slot_errors(z2, z3, PORT)
        assert (e.eps, e.delta) == (ref.eps, ref.delta)
        paper = formation_errors(z2, z3, D, SlotTarget(D, D, 0.0))
        assert (paper.eps, paper.delta) == (formation_errors(z2, z3, D).eps, z3 - z2)
    x, y = PORT.position
    at_slot = formation_errors(*_ranges(x, y), D, target)
    assert abs(at_slot.eps) < 1e-12 and abs(at_slot.delta) < 1e-12


def _ranges(x: float, y: float) -> tuple[float, float]:
    return math.hypot(x, y + D / 2), math.hypot(x, y - D / 2)


def test_a_follower_config_with_a_slot_knows_its_goal_and_set_d_scales_it():
    cfg = FollowerConfig(sysid=4, followers=(1, 4), slot=(PORT.r2, PORT.r3), speed_prior=0.5)
    gx, gy = cfg.goal
    assert gx == pytest.approx(-10.0) and gy == pytest.approx(-4.5)
    assert cfg.slot_target.behind == pytest.approx(10.0)
    wide = cfg.with_side(26.0)
    assert wide.d == 26.0 and wide.slot == pytest.approx((2 * PORT.r2, 2 * PORT.r3))
    assert wide.goal == pytest.approx((-20.0, -9.0))  # the shape kept, twice the size
    paper = FollowerConfig().with_side(20.0)
    assert paper.slot is None and paper.goal is None


def test_the_follower_core_acts_on_its_slot_and_the_set_d_command_scales_it():
    cfg = FollowerConfig(sysid=4, followers=(1, 4), slot=(PORT.r2, PORT.r3), speed_prior=0.5,
                         estimator="joint")
    f = Follower(cfg)
    assert f.estimate.joint.goal == pytest.approx((-10.0, -4.5))  # the prior, not the apex
    assert f.formation.slot == cfg.slot_target
    assert f.set_d(19.5).accepted
    assert f.cfg.slot == pytest.approx((1.5 * PORT.r2, 1.5 * PORT.r3))
    assert f.formation.slot.behind == pytest.approx(15.0)
    assert f.estimate.joint.goal == pytest.approx((-15.0, -6.75))
    assert not f.set_d(-1.0).accepted and f.cfg.d == 19.5  # refused, nothing changed


def test_a_slot_with_the_range_only_heading_is_refused():
    with pytest.raises(ValueError, match="paper's triangle"):
        FollowerConfig(slot=(PORT.r2, PORT.r3), heading_source="ranges")
    with pytest.raises(ValueError, match="do not close a triangle"):
        FollowerConfig(slot=(3.0, 30.0))


def test_the_start_lane_is_centred_on_the_slot_and_the_paper_lane_is_unchanged():
    cfg = StartConfig()
    assert lane(1.0, D, cfg) == lane(1.0, D, cfg, 0.0) == (0.0, 0.5 * D - cfg.clearance)
    centre, width = lane(0.0, D, cfg, -4.5)
    inner = 0.5 * D - cfg.clearance
    assert centre == max(-inner, -4.5) and width == inner - abs(centre)
    # side by side, unsure of the side: each moves sideways towards its own slot
    vp = start_velocity((-11.0, 0.0), False, D, cfg, goal=PORT.position)
    vs = start_velocity((-11.0, 0.0), False, D, cfg, goal=(PORT.position[0], 4.5))
    assert vp[1] < 0.0 < vs[1]
    assert start_velocity((-11.0, 0.0), False, D, cfg)[1] == 0.0  # the apex: on the centre


def _pings(f: Follower, t_end: float) -> list[tuple[float, int]]:
    nav = NavSample(t=0.0, heading=0.0, yaw_rate=0.0, surge=0.0)
    out = []
    for k in range(round(t_end / 0.1) + 1):
        t = k * 0.1
        f.on_sensors(nav)
        for tx in f.tick(t).acoustic:
            out.append((round(tx.t_send, 6), f.ranging.cfg.slot))
            f.ranging.expire(t + 10.0)
    return out


def test_tdma_with_k_followers_interleaves_their_pings():
    one = Follower(FollowerConfig())
    second = Follower(FollowerConfig(sysid=4, followers=(1, 4)))
    first = Follower(FollowerConfig(sysid=1, followers=(1, 4)))
    assert [t for t, _ in _pings(one, 8.0)] == [0.0, 2.0, 4.0, 6.0, 8.0]
    assert [t for t, _ in _pings(first, 8.0)] == [0.0, 4.0, 8.0]
    assert [t for t, _ in _pings(second, 8.0)] == [2.0, 6.0]
    assert first.ranging.cfg.slot == second.ranging.cfg.slot == 4.0


def _leader(followers: tuple[int, ...]) -> Leader:
    far = (500.0, 0.0)
    return Leader(LeaderCoreConfig(followers=followers), 2, Path([Line((0.0, 0.0), far)]),
                  lateral=-6.5, v_d=0.5, neighbours=(3,))


def _fly(leader: Leader, t_end: float, codes: dict[int, int], depth: dict[int, float]) -> None:
    """Tick ``leader`` to ``t_end`` [s]; each follower of ``codes`` pings every 4 s with
    its mode code (and depth)."""
    codecs = {i: AcousticCodec(i, known_systems=(2,)) for i in codes}
    for k in range(round(t_end / 0.1) + 1):
        t = k * 0.1
        leader.on_sensors(NavSample(t=t, heading=0.0, yaw_rate=0.0, surge=0.5, x=0.05 * t,
                                    y=-6.5, common_offset=0.0))
        if k % 40 == 0:
            for i, code in codes.items():
                ping = RangePing(src=i, target=2, seq=k % 256, status=code,
                                 depth=depth.get(i))
                leader.on_packet(t, t, codecs[i].encode(ping))
        leader.tick(t)


def test_a_leader_keeps_each_follower_apart_and_pauses_when_any_one_is_lost():
    leader = _leader((1, 4))
    ok, lost = MODE_CODES[Mode.IN_FORMATION], MODE_CODES[Mode.LOST]
    _fly(leader, 10.0, {1: ok, 4: ok}, {4: 6.0})
    assert leader.modes.mode is LeaderMode.FOLLOWING
    assert leader.heard.by_id[4].depth == 6.0 and leader.heard.by_id[1].depth is None
    assert leader.follower_code == ok and leader.follower_depth is None  # the first's
    _fly(leader, 30.0, {1: ok, 4: lost}, {})
    assert leader.modes.mode is LeaderMode.PAUSED
    reasons = [tr.reason for tr in leader.drain_transitions()]
    assert any("follower 4 reports lost" in r for r in reasons), reasons
    assert leader.follower_code == ok  # follower 1 is fine: its telemetry says so


def test_a_leader_of_one_follower_gives_the_reasons_of_before():
    leader = _leader((1,))
    _fly(leader, 30.0, {1: MODE_CODES[Mode.LOST]}, {})
    reasons = [tr.reason for tr in leader.drain_transitions()]
    assert any(r.startswith("follower reports lost for") for r in reasons), reasons


def test_a_silent_follower_of_a_fleet_pauses_the_leader_naming_it():
    leader = _leader((1, 4))
    ok = MODE_CODES[Mode.IN_FORMATION]
    _fly(leader, 8.0, {1: ok, 4: ok}, {})
    _fly_more = leader.cfg.follower_silent_after + 10.0
    codec = AcousticCodec(1, known_systems=(2,))
    for k in range(81, round((8.0 + _fly_more) / 0.1)):
        t = k * 0.1
        leader.on_sensors(NavSample(t=t, heading=0.0, yaw_rate=0.0, surge=0.5, x=0.05 * t,
                                    y=-6.5, common_offset=0.0))
        if k % 40 == 0:  # only follower 1 is heard
            leader.on_packet(t, t, codec.encode(RangePing(src=1, target=2, seq=k % 256,
                                                          status=ok)))
        leader.tick(t)
    assert leader.modes.mode is LeaderMode.PAUSED
    assert any("no ping from follower 4" in tr.reason for tr in leader.drain_transitions())



def test_the_paper_slots_turn_feedforward_is_that_of_before_bit_for_bit():
    """The improved missions' outputs hang on the last bit of this angle: the paper's
    lever ``sqrt(3)/2 d`` multiplied in the order of before (rate * sqrt(3)/2 * d); at this
    rate and heading the other order gives another psi_ref."""
    gains = FormationGains(turn_feedforward=True)
    rate, psi_f = 141 * 1e-4, 1.3  # [rad/s], [rad]; the angle is under the 30 deg limit
    c = FormationController(gains, D)
    c.xi = 0.5
    _, psi_ref = c.step(1.0, 11.0, 11.0, psi_f, rate)  # delta 0: psi_f - feed-forward
    assert psi_ref == wrap_pi(psi_f - math.atan2(rate * (math.sqrt(3.0) / 2.0) * D, 0.5))
    assert psi_ref != wrap_pi(psi_f - math.atan2(rate * (math.sqrt(3.0) / 2.0 * D), 0.5))
    s = FormationController(gains, D, SlotTarget(PORT.r2, PORT.r3, 10.0))
    s.xi = 0.5
    _, psi_slot = s.step(1.0, PORT.r2, PORT.r3, psi_f, rate)
    assert psi_slot == pytest.approx(psi_f - math.atan2(rate * 10.0, 0.5), abs=1e-12)
