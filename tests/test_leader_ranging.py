"""The leaders' side of the ranging schemes (roles/leader_ranging.py) in the real leader
core: a broadcast ping answered by both leaders after their own delays (replies apart at
the follower), pings not theirs ignored, a status frame heard but not answered, and owtt
frames at the start of each of the leader's slots on the common clock."""

from __future__ import annotations

import math

import pytest
from conftest import MISSIONS

from medusa_onboard.acoustics.messages import BROADCAST, AcousticCodec, LeaderFrame, RangePing
from medusa_onboard.guidance.paths import path_from_config
from medusa_onboard.roles.core_io import NavSample
from medusa_onboard.roles.leader import Leader
from medusa_onboard.roles.leader_ranging import FRAME_LOOKAHEAD
from sitl.mission import load_mission

C = 1500.0


def _leaders(mission: str) -> tuple[dict[int, Leader], object]:
    lm = load_mission(MISSIONS / mission)
    centre = path_from_config(lm.mission.path)
    leaders = {i: Leader(lm.leader, i, centre, lat, lm.mission.formation.speed,
                         tuple(j for j in (2, 3) if j != i))
               for i, lat in zip((2, 3), lm.leader_offsets(), strict=True)}
    return leaders, lm


def _nav(t: float, offset: float | None = 0.0) -> NavSample:
    return NavSample(t=t, heading=-math.pi / 2, yaw_rate=0.0, surge=0.5, x=120.0, y=120.0,
                     common_offset=offset)


def test_both_leaders_answer_a_broadcast_ping_after_their_own_delays_apart_at_the_follower():
    leaders, lm = _leaders("paper_lawnmower_broadcast.toml")
    timing = lm.mission.ranging.broadcast.timing
    ping = AcousticCodec(1, (2, 3)).encode(RangePing(1, BROADCAST, 5, status=3))
    d = lm.mission.formation.d
    r = {2: d, 3: d + 0.9 * d}  # the worst geometry the spacing assumes: |r2 - r3| <= d
    arrivals = []
    rx = AcousticCodec(1, (2, 3))
    for i, leader in leaders.items():
        leader.on_sensors(_nav(10.0))
        t_rx = 10.0 + r[i] / C
        (tx,) = leader.on_packet(t_rx + 0.29, t_rx, ping)
        assert tx.t_send == pytest.approx(t_rx + timing.delay_of(i))
        (reply,) = rx.decode(tx.build(tx.t_send))
        assert (reply.src, reply.target, reply.seq) == (i, 1, 5)
        assert leader.follower_code == 3 and leader.follower_heard is not None
        arrivals.append(tx.t_send + r[i] / C)
    first, second = sorted(arrivals)
    assert second - first >= timing.reply_airtime + timing.guard  # no overlap at the follower


def test_a_broadcast_leader_ignores_a_ping_to_one_leader_and_a_tdma_leader_a_broadcast():
    bc, _ = _leaders("paper_lawnmower_broadcast.toml")
    tdma, _ = _leaders("paper_lawnmower_improved.toml")
    codec = AcousticCodec(1, (2, 3))
    assert bc[2].on_packet(1.0, 1.0, codec.encode(RangePing(1, 2, 1))) == []
    assert tdma[2].on_packet(1.0, 1.0, codec.encode(RangePing(1, BROADCAST, 2))) == []
    assert len(tdma[2].on_packet(2.0, 2.0, codec.encode(RangePing(1, 2, 3)))) == 1
    assert bc[2].responder.pings_ignored == 1 and tdma[2].responder.pings_answered == 1


def test_an_owtt_status_frame_is_heard_not_answered():
    leaders, _ = _leaders("paper_lawnmower_owtt.toml")
    status = AcousticCodec(1, (2, 3)).encode(RangePing(1, 1, 9, status=5, depth=2.0))
    leader = leaders[3]
    assert leader.on_packet(4.0, 3.9, status) == []
    assert leader.follower_code == 5 and leader.follower_heard == 4.0
    assert leader.follower_depth == pytest.approx(2.0)


@pytest.mark.parametrize("offset", [0.0, 1234.5678])
def test_owtt_frames_go_out_at_the_start_of_the_leaders_slots(offset: float):
    """Ticked at 10 Hz for 60 s, each leader queues one frame per slot of its own, due at
    the slot's start on the common clock (``t + common_offset``), carrying the slot."""
    leaders, lm = _leaders("paper_lawnmower_owtt.toml")
    cfg = lm.plan.ranging.owtt
    rx = AcousticCodec(1, (2, 3))
    for i, leader in leaders.items():
        sent = []
        for k in range(600):
            t = 0.1 * k
            leader.on_sensors(_nav(t, offset))
            for tx in leader.tick(t).acoustic:
                (frame,) = rx.decode(tx.build(tx.t_send))
                assert isinstance(frame, LeaderFrame) and frame.src == i
                sent.append((frame.slot, tx.t_send))
        due = [n for n in range(2000) if cfg.leader_of(n) == i
               and offset <= cfg.leader_slot_time(n) <= offset + 59.9 + FRAME_LOOKAHEAD]
        assert len(due) >= 20 and [n for n, _ in sent] == due
        for n, t_send in sent:
            assert t_send == pytest.approx(cfg.leader_slot_time(n) - offset, abs=1e-9)


def test_no_owtt_frame_before_gnss_time():
    leaders, _ = _leaders("paper_lawnmower_owtt.toml")
    leader = leaders[2]
    for k in range(50):
        leader.on_sensors(_nav(0.1 * k, offset=None))
        assert leader.tick(0.1 * k).acoustic == []
