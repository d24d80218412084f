"""MEDUSA_LEADER_FRAME (the owtt scheme's leader frame) on the wire: its codec against
pymavlink, its length against the channel, malformed frames counted and dropped, and the
follower resolving its 16-bit slot number on its own clock."""

from __future__ import annotations

import math

import pytest

from medusa_onboard.acoustics.messages import (
    CRAB_STEP,
    HEADING_STEP,
    LEADER_FRAME_BYTES,
    SLOT_WRAP,
    AcousticCodec,
    LeaderFrame,
)
from medusa_onboard.acoustics.owtt_schedule import OwttConfig, OwttFollower
from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.dialect import medusa as m

C = 1500.0


def _leader() -> AcousticCodec:
    return AcousticCodec(3, known_systems=(1, 2))


def _follower() -> AcousticCodec:
    return AcousticCodec(1, known_systems=(2, 3))


def test_round_trip_and_pymavlink_parses_it() -> None:
    frame = LeaderFrame(3, 70001, heading=1.0, progress=1234.56, crab=math.radians(-2.0))
    wire = _leader().encode(frame)
    assert len(wire) == LEADER_FRAME_BYTES
    (got,) = _follower().decode(wire)
    assert got.src == 3 and got.slot == 70001 % SLOT_WRAP
    assert abs(wrap_pi(got.heading - 1.0)) <= HEADING_STEP / 2
    assert got.progress == pytest.approx(1234.6)
    assert abs(got.crab - math.radians(-2.0)) <= CRAB_STEP / 2
    mav = m.MAVLink(None)
    msg = mav.parse_char(wire)
    assert msg.get_type() == "MEDUSA_LEADER_FRAME"
    assert (msg.slot, msg.crab, msg.progress) == (70001 % SLOT_WRAP, -8, 12346)


def test_frame_bytes_and_airtime_fit_the_default_slot() -> None:
    """The longest frame (a crab) is LEADER_FRAME_BYTES; at 500 bit/s its airtime is
    within OwttConfig's frame_airtime, which the slot is checked against."""
    longest = _leader().encode(LeaderFrame(3, 65535, 1.0, 6553.5, crab=0.1))
    assert len(longest) == LEADER_FRAME_BYTES
    assert len(_leader().encode(LeaderFrame(3, 5, 1.0, 10.0))) == LEADER_FRAME_BYTES - 1
    assert OwttConfig().frame_airtime >= 8 * LEADER_FRAME_BYTES / 500.0


def test_progress_saturates_and_nan_is_zero() -> None:
    f, leader = _follower(), _leader()
    (a,) = f.decode(leader.encode(LeaderFrame(3, 1, 0.5, 1e6)))
    (b,) = f.decode(leader.encode(LeaderFrame(3, 2, 0.5, math.nan)))
    (c,) = f.decode(leader.encode(LeaderFrame(3, 3, 0.5, -5.0)))
    assert a.progress == pytest.approx(6553.5) and b.progress == 0.0 and c.progress == 0.0


@pytest.mark.parametrize("damage", ["crc", "cut", "length"])
def test_malformed_leader_frames_are_counted_and_dropped(damage: str) -> None:
    wire = bytearray(_leader().encode(LeaderFrame(3, 9, 1.0, 50.0, 0.01)))
    if damage == "crc":
        wire[12] ^= 0x40
    elif damage == "cut":
        wire = wire[:-3]
    else:
        wire[1] += 3  # declares more payload than the packet holds
    f = _follower()
    assert f.decode(bytes(wire)) == []
    counted = f.stats.bad_crc + f.stats.truncated
    assert counted == 1 and f.stats.frames_ok == 0
    good = AcousticCodec(2, known_systems=(1,)).encode(LeaderFrame(2, 10, 1.0, 50.0))
    assert len(f.decode(bytes(wire) + good)) == 1  # the next frame in the packet survives


def test_a_follower_resolves_the_slot_wrap_on_its_clock() -> None:
    """A day on: the 16-bit slot number wrapped; the follower's clock says which."""
    cfg = OwttConfig(status_every=6, status_slot=1.5, slot=1.0)
    n = 3 * SLOT_WRAP + 7  # a slot of leader 3 (odd)
    t_n = cfg.leader_slot_time(n)
    f = OwttFollower(cfg, 1, t_start=t_n - 5.0)
    r = 20.0
    pr = f.on_frame(t_n + r / C, LeaderFrame(3, n % SLOT_WRAP))
    assert pr is not None and pr.t_slot == t_n and pr.rho == pytest.approx(r)
