"""The acoustic channel in 3-D: slant ranges between transducers at depth, the
sound-speed profile's straight-ray travel time, and the 2-D arithmetic kept at dz == 0."""

from __future__ import annotations

import math

import pytest
from conftest import MISSIONS

from medusa_onboard.common.config import ConfigError
from sitl.mission import load_mission
from sitl.physics.channel import AcousticChannel, ChannelConfig
from sitl.physics.sound_speed import SoundSpeedProfile

FRAME = bytes(range(1, 16))
TURNAROUND = 1.0


def _exchange(cfg: ChannelConfig, pos: dict) -> tuple[float, float]:
    """(one-way t_rx_start - t_tx of the ping, two-way range a modem at the nominal c
    measures) between node 1 and node 2 at ``pos``."""
    ch = AcousticChannel(cfg, [1, 2], seed=3)
    ch.transmit(10.0, 1, FRAME, pos)
    (ping,) = ch.poll(ch.next_event_time())
    ch.transmit(ping.t_rx_start + TURNAROUND, 2, FRAME, pos)
    (reply,) = ch.poll(ch.next_event_time())
    c = cfg.sound_speed
    return ping.t_rx_start - 10.0, c * ((reply.t_rx_start - 10.0) - TURNAROUND) / 2.0


def test_a_follower_10_m_deep_under_a_13_m_horizontal_offset_measures_the_slant_range():
    slant = math.sqrt(13.0**2 + 10.0**2)  # 16.40 m
    one_way, r = _exchange(ChannelConfig(), {1: (0.0, 0.0, 10.0), 2: (5.0, 12.0, 0.0)})
    assert one_way == pytest.approx(slant / 1500.0, rel=1e-12)
    assert r == pytest.approx(slant, abs=1e-9)
    assert r - 13.0 == pytest.approx(3.40, abs=0.01)  # what the 2-D world would have missed


def test_max_range_applies_to_the_3d_distance():
    cfg = ChannelConfig(max_range=15.0)
    ch = AcousticChannel(cfg, [1, 2], seed=0)
    ch.transmit(0.0, 1, FRAME, {1: (0.0, 0.0, 10.0), 2: (13.0, 0.0, 0.0)})  # 16.4 m slant
    assert ch.stats.out_of_range == 1
    ch.transmit(5.0, 1, FRAME, {1: (0.0, 0.0, 0.0), 2: (13.0, 0.0, 0.0)})
    assert ch.stats.out_of_range == 1 and ch.pending == 1


@pytest.mark.parametrize("dx, dy", [(9.0, 12.0), (0.1, 3e-7), (123.456, -78.9)])
def test_dz_zero_keeps_the_2d_arithmetic_bit_for_bit(dx, dy):
    """At equal depths (or positions given as (x, y)) the delay is hypot(dx, dy) / c with
    the same float operations as the 2-D channel: equal bits, not just close."""
    for pos in ({1: (1.0, 2.0), 2: (1.0 + dx, 2.0 + dy)},
                {1: (1.0, 2.0, 0.7), 2: (1.0 + dx, 2.0 + dy, 0.7)}):
        ch = AcousticChannel(ChannelConfig(), [1, 2], seed=0)
        ch.transmit(100.0, 1, FRAME, pos)
        (d,) = ch.poll(ch.next_event_time())
        assert d.t_rx_start == 100.0 + math.hypot((1.0 + dx) - 1.0, (2.0 + dy) - 2.0) / 1500.0


def test_profile_travel_time_matches_a_hand_computation_across_a_knot():
    """c = 1500 m/s down to 5 m, then falling 2 (m/s)/m to 1470 m/s at 20 m. A ray from
    0.5 m to 10.5 m depth over 24 m horizontally: integral of dz/c by hand."""
    prof = [[0.0, 1500.0], [5.0, 1500.0], [20.0, 1470.0]]
    # 0.5..5 at 1500; 5..10.5: c from 1500 to 1489, integral = 5.5 ln(1500/1489) / 11
    slowness = 4.5 / 1500.0 + 5.5 * math.log(1500.0 / 1489.0) / 11.0
    c_h = 10.0 / slowness
    length = math.hypot(24.0, 10.0)  # 26 m
    assert SoundSpeedProfile(prof).travel_time(length, 0.5, 10.5) == pytest.approx(
        length / c_h, rel=1e-12)
    assert SoundSpeedProfile(prof).harmonic_mean(10.5, 0.5) == pytest.approx(c_h, rel=1e-12)
    cfg = ChannelConfig(sound_speed_profile=prof)
    one_way, _ = _exchange(cfg, {1: (0.0, 0.0, 10.5), 2: (24.0, 0.0, 0.5)})
    assert one_way == pytest.approx(length / c_h, rel=1e-12)
    assert 1489.0 < c_h < 1500.0


def test_profile_beyond_its_ends_and_horizontal_rays():
    p = SoundSpeedProfile([[2.0, 1490.0], [10.0, 1510.0]])
    assert p.speed(0.0) == 1490.0 and p.speed(50.0) == 1510.0 and p.speed(6.0) == 1500.0
    assert p.harmonic_mean(6.0, 6.0) == 1500.0
    assert p.travel_time(30.0, 20.0, 40.0) == pytest.approx(30.0 / 1510.0, rel=1e-12)


@pytest.mark.parametrize("profile, reason", [
    ([[0.0, 1500.0], [0.0, 1490.0]], "increase strictly"),
    ([[0.0, -1.0]], "c > 0"),
    ([], "at least one"),
])
def test_a_bad_profile_is_refused_naming_file_key_and_reason(profile, reason, tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(f'extends = "{(MISSIONS / "paper_lawnmower.toml").as_posix()}"\n'
                 f"[channel]\nsound_speed_profile = {profile}\n")
    with pytest.raises(ConfigError) as e:
        load_mission(f)
    msg = str(e.value)
    assert "bad.toml" in msg and "sound_speed_profile" in msg and reason in msg
