"""The follower's depth on its range ping: the byte's codec, the frame, truncation."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from medusa_onboard.acoustics.depth_byte import (
    DEPTH_MAX,
    DEPTH_STEP,
    byte_to_depth,
    depth_to_byte,
)
from medusa_onboard.acoustics.messages import AcousticCodec, RangePing
from medusa_onboard.dialect import medusa as m

# Frames of the dialect before the depth field (the same codec, seq 0, 1, 2 in turn):
# a ping without a depth must stay exactly these bytes.
TODAY = (
    (RangePing(1, 2, 9, status=5), "fd030000000101f8a70002090532a3"),
    (RangePing(1, 3, 200, status=3), "fd030000010101f8a70003c8033897"),
    (RangePing(1, 2, 0), "fd010000020101f8a70002ec69"),
)


def test_a_ping_without_depth_is_byte_for_byte_the_ping_of_before() -> None:
    codec = AcousticCodec(1, [2, 3])
    for ping, frame in TODAY:
        assert codec.encode(ping).hex() == frame
        assert ping.depth is None


@pytest.mark.parametrize(("depth", "byte"), [
    (None, 0), (float("nan"), 0), (float("inf"), 0), (-3.0, 1), (0.0, 1), (0.12, 1),
    (0.125, 2), (0.25, 2), (10.0, 41), (63.5, 255), (63.6, 255), (200.0, 255),
])
def test_depth_byte_encoding(depth: float | None, byte: int) -> None:
    assert depth_to_byte(depth) == byte


def test_byte_zero_is_no_depth_and_the_range_is_0_to_63_5_m() -> None:
    assert byte_to_depth(0) is None
    assert byte_to_depth(1) == 0.0
    assert byte_to_depth(255) == DEPTH_MAX == 63.5
    with pytest.raises(ValueError, match="0..255"):
        byte_to_depth(256)


@settings(derandomize=True, max_examples=300, deadline=None)
@given(st.floats(0.0, DEPTH_MAX))
def test_depth_within_half_a_step(depth: float) -> None:
    got = byte_to_depth(depth_to_byte(depth))
    assert got is not None
    assert abs(got - depth) <= DEPTH_STEP / 2 + 1e-12


def test_ping_with_depth_is_16_bytes_matches_pymavlink_and_round_trips() -> None:
    follower, leader = AcousticCodec(1, [2]), AcousticCodec(2, [1])
    frame = follower.encode(RangePing(1, 2, 9, status=3, depth=12.3))
    assert len(frame) == 16
    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    assert frame == m.MAVLink_medusa_range_ping_message(2, 9, 3, 1 + 49).pack(mav)
    assert leader.decode(frame) == [RangePing(1, 2, 9, 3, 12.25)]
    # at the surface (0 m) the byte is 1: sent, not truncated; no status: 0 is still sent
    frame = follower.encode(RangePing(1, 2, 10, depth=0.0))
    assert len(frame) == 16
    assert leader.decode(frame) == [RangePing(1, 2, 10, 0, 0.0)]


def test_pymavlink_reads_the_depth_byte() -> None:
    frame = AcousticCodec(1, [2]).encode(RangePing(1, 2, 7, status=2, depth=40.0))
    (msg,) = m.MAVLink(None, srcSystem=2, srcComponent=1).parse_buffer(frame)
    assert (msg.status, msg.depth) == (2, 161)
    assert byte_to_depth(msg.depth) == 40.0
