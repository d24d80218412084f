"""Acoustic messages: heading byte codec, MAVLink 2 encoding and packet parsing."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from medusa_onboard.acoustics import messages as mm
from medusa_onboard.acoustics.messages import (
    HEADING_STEP,
    AcousticCodec,
    RangePing,
    RangeReply,
    byte_to_heading,
    heading_to_byte,
)
from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.dialect import medusa as m

HALF_STEP = HEADING_STEP / 2.0

# Deterministic property tests: MAVLink's CRC-16 lets ~2**-16 of length-byte corruptions
# through (see medusa_onboard.acoustics.messages), so a random search could, very rarely, stumble on
# one; derandomizing keeps the suite reproducible.
PROPERTY = settings(derandomize=True, max_examples=300, deadline=None)


def _counters(codec: AcousticCodec) -> dict[str, int]:
    d = codec.stats.as_dict()
    d.pop("packets")
    return {k: v for k, v in d.items() if v}


def _pymavlink(sysid: int, seq: int = 0) -> m.MAVLink:
    mav = m.MAVLink(None, srcSystem=sysid, srcComponent=1)
    mav.seq = seq
    return mav


# ---------------------------------------------------------------- heading codec


def test_heading_step_is_360_over_256_degrees() -> None:
    assert math.degrees(HEADING_STEP) == pytest.approx(1.40625)
    assert math.degrees(HALF_STEP) == pytest.approx(0.703125)


@pytest.mark.parametrize(
    ("deg", "byte"),
    [
        (0, 0),
        (90, 64),
        (180, 128),
        (-180, 128),
        (-90, 192),
        (270, 192),
        (360, 0),
        (-1, 255),
        (720 + 45, 32),
        (359.5, 0),
    ],
)
def test_heading_to_byte_cardinal_points_and_wrap(deg: float, byte: int) -> None:
    assert heading_to_byte(math.radians(deg)) == byte


def test_heading_rounds_to_nearest_step() -> None:
    assert heading_to_byte(0.49 * HEADING_STEP) == 0
    assert heading_to_byte(0.51 * HEADING_STEP) == 1
    assert heading_to_byte(-0.49 * HEADING_STEP) == 0
    assert heading_to_byte(-0.51 * HEADING_STEP) == 255
    assert heading_to_byte(10.5 * HEADING_STEP) == 11  # halves round up


def test_byte_to_heading_range_and_inverse() -> None:
    values = [byte_to_heading(b) for b in range(256)]
    assert all(-math.pi <= v < math.pi for v in values)
    assert byte_to_heading(0) == 0.0
    assert byte_to_heading(64) == pytest.approx(math.pi / 2)
    assert byte_to_heading(128) == pytest.approx(-math.pi)
    assert byte_to_heading(192) == pytest.approx(-math.pi / 2)
    assert [heading_to_byte(v) for v in values] == list(range(256))


@given(st.floats(min_value=-1e4, max_value=1e4, allow_nan=False))
def test_heading_quantisation_error_is_at_most_half_a_step(psi: float) -> None:
    err = wrap_pi(byte_to_heading(heading_to_byte(psi)) - psi)
    assert abs(err) <= HALF_STEP + 1e-9


def test_heading_max_error_is_reached_near_half_steps() -> None:
    worst = max(
        abs(wrap_pi(byte_to_heading(heading_to_byte(psi)) - psi))
        for psi in (k * 1e-4 for k in range(-31416, 31416))
    )
    assert math.degrees(worst) == pytest.approx(0.703, abs=0.01)


def test_heading_codec_rejects_bad_input() -> None:
    with pytest.raises(ValueError):
        heading_to_byte(math.nan)
    with pytest.raises(ValueError):
        heading_to_byte(math.inf)
    with pytest.raises(ValueError):
        byte_to_heading(256)
    with pytest.raises(ValueError):
        byte_to_heading(-1)


# ---------------------------------------------------------------- encoding


def test_round_trip_ping_and_reply() -> None:
    follower = AcousticCodec(1, known_systems=[2, 3])
    leader = AcousticCodec(2, known_systems=[1, 3])
    ping = RangePing(src=1, target=2, seq=200)
    assert leader.decode(follower.encode(ping)) == [ping]
    reply = leader.encode(RangeReply(src=2, target=1, seq=200, heading=math.radians(-30.0)))
    (got,) = follower.decode(reply)
    assert (got.src, got.target, got.seq) == (2, 1, 200)
    assert abs(wrap_pi(got.heading - math.radians(-30.0))) <= HALF_STEP
    assert follower.stats.frames_ok == leader.stats.frames_ok == 1


def test_frames_match_pymavlink_byte_for_byte() -> None:
    codec = AcousticCodec(3, [1], compid=7)
    for seq in range(3):
        ours = codec.encode(RangeReply(3, 1, 10 + seq, byte_to_heading(100)))
        mav = m.MAVLink(None, srcSystem=3, srcComponent=7)
        mav.seq = seq
        theirs = m.MAVLink_medusa_range_reply_message(1, 10 + seq, 100).pack(mav)
        assert ours == theirs
    ping = AcousticCodec(1, [2]).encode(RangePing(1, 2, 0))  # truncated payload
    assert ping == m.MAVLink_medusa_range_ping_message(2, 0).pack(_pymavlink(1))
    assert len(ping) == 13


def test_pymavlink_parses_our_frames_and_we_parse_theirs() -> None:
    frame = AcousticCodec(2, [1]).encode(RangeReply(2, 1, 33, math.pi / 2))
    (msg,) = _pymavlink(1).parse_buffer(frame)
    assert (msg.get_srcSystem(), msg.target_system, msg.seq, msg.heading) == (2, 1, 33, 64)
    theirs = m.MAVLink_medusa_range_ping_message(3, 44).pack(_pymavlink(1, seq=9))
    assert AcousticCodec(3, [1]).decode(theirs) == [RangePing(1, 3, 44)]


def test_frame_sizes() -> None:
    c = AcousticCodec(2, [1])
    assert len(AcousticCodec(1, [2]).encode(RangePing(1, 2, 5))) == 14
    assert len(c.encode(RangeReply(2, 1, 5, 1.0))) == 15
    assert len(c.encode(RangeReply(2, 1, 5, 0.0))) == 14  # north: trailing zero truncated


def test_ping_status_and_reply_crab_round_trip_and_match_pymavlink() -> None:
    """The follower's mode (ping status) and the leader's crab (reply, signed 0.25 deg
    steps) are MAVLink 2 extension fields: a ping with a status is 15 bytes, a reply with a
    crab 16, pymavlink packs them the same, and 0 costs no byte."""
    follower, leader = AcousticCodec(1, [2]), AcousticCodec(2, [1])
    ping = follower.encode(RangePing(1, 2, 9, status=5))
    assert len(ping) == 15
    assert ping == m.MAVLink_medusa_range_ping_message(2, 9, 5).pack(_pymavlink(1))
    assert leader.decode(ping) == [RangePing(1, 2, 9, 5)]
    for crab_deg, steps in ((-3.1, -12), (0.13, 1), (40.0, 127), (-40.0, -127)):
        frame = leader.encode(RangeReply(2, 1, 9, 1.0, crab=math.radians(crab_deg)))
        assert len(frame) == 16
        mav = _pymavlink(2, seq=frame[4])
        assert frame == m.MAVLink_medusa_range_reply_message(1, 9, heading_to_byte(1.0),
                                                             steps).pack(mav)
        (got,) = follower.decode(frame)
        assert got.crab == pytest.approx(steps * mm.CRAB_STEP)
    assert len(leader.encode(RangeReply(2, 1, 9, 1.0, crab=math.nan))) == 15
    with pytest.raises(ValueError):
        follower.encode(RangePing(1, 2, 0, status=16))


def test_packet_sequence_increments_and_wraps() -> None:
    c = AcousticCodec(1, [2])
    seqs = [c.encode(RangePing(1, 2, 0))[4] for _ in range(258)]
    assert seqs[:3] == [0, 1, 2]
    assert seqs[255:] == [255, 0, 1]


def test_encode_rejects_wrong_source_and_out_of_range_fields() -> None:
    c = AcousticCodec(1, [2])
    with pytest.raises(ValueError):
        c.encode(RangePing(src=2, target=1, seq=0))
    with pytest.raises(ValueError):
        c.encode(RangePing(1, 2, 256))
    with pytest.raises(ValueError):
        c.encode(RangePing(1, -1, 0))
    with pytest.raises(ValueError):
        AcousticCodec(0, [1])


# ---------------------------------------------------------------- drop reasons


@pytest.fixture
def follower() -> AcousticCodec:
    return AcousticCodec(1, known_systems=[2, 3])


def _reply(src: int = 2, seq: int = 4) -> bytes:
    return m.MAVLink_medusa_range_reply_message(1, 7, 90).pack(_pymavlink(src, seq))


def test_good_frame_counts_only_ok(follower: AcousticCodec) -> None:
    assert len(follower.decode(_reply())) == 1
    assert _counters(follower) == {"frames_ok": 1}
    assert follower.stats.packets == 1


def test_bad_crc_counted_once(follower: AcousticCodec) -> None:
    f = bytearray(_reply())
    f[-1] ^= 0x01
    assert follower.decode(bytes(f)) == []
    assert _counters(follower) == {"bad_crc": 1}


def test_truncated_counted_once(follower: AcousticCodec) -> None:
    assert follower.decode(_reply()[:-1]) == []
    assert _counters(follower) == {"truncated": 1}


def test_unknown_msgid_counted_once(follower: AcousticCodec) -> None:
    hb = m.MAVLink_heartbeat_message(12, 0, 0, 0, 4, 3).pack(_pymavlink(2))
    assert follower.decode(hb) == []
    assert _counters(follower) == {"unknown_msgid": 1}


def test_unknown_system_counted_once(follower: AcousticCodec) -> None:
    assert follower.decode(_reply(src=9)) == []
    assert _counters(follower) == {"unknown_system": 1}


def test_own_echo_counted_once(follower: AcousticCodec) -> None:
    assert follower.decode(follower.encode(RangePing(1, 2, 3))) == []
    assert _counters(follower) == {"own_echo": 1}


def test_duplicate_counted_once(follower: AcousticCodec) -> None:
    f = _reply(seq=4)
    assert len(follower.decode(f)) == 1
    assert follower.decode(f) == []
    assert _counters(follower) == {"frames_ok": 1, "duplicates": 1}


def test_garbage_bytes_counted(follower: AcousticCodec) -> None:
    assert follower.decode(bytes(range(15))) == []
    assert _counters(follower) == {"garbage_bytes": 15}


def test_signed_frame_dropped(follower: AcousticCodec) -> None:
    mav = _pymavlink(2)
    mav.signing.secret_key = bytes(range(32))
    mav.signing.sign_outgoing = True
    f = m.MAVLink_medusa_range_ping_message(1, 5).pack(mav)
    assert len(f) == 14 + 13
    assert follower.decode(f) == []
    assert _counters(follower) == {"signed": 1}


def test_duplicate_is_same_source_and_packet_seq_as_last_accepted(
    follower: AcousticCodec,
) -> None:
    assert len(follower.decode(_reply(src=2, seq=4))) == 1
    assert len(follower.decode(_reply(src=3, seq=4))) == 1  # other source: not a duplicate
    assert len(follower.decode(_reply(src=2, seq=5))) == 1
    assert len(follower.decode(_reply(src=2, seq=4))) == 1  # not the *last* one of src 2
    assert follower.stats.duplicates == 0


# ---------------------------------------------------------------- packets


def test_several_frames_in_one_packet(follower: AcousticCodec) -> None:
    packet = _reply(src=2, seq=1) + _reply(src=3, seq=1) + _reply(src=2, seq=2)
    assert [msg.src for msg in follower.decode(packet)] == [2, 3, 2]
    assert _counters(follower) == {"frames_ok": 3}


def test_valid_frame_after_garbage_in_same_packet_is_recovered(follower: AcousticCodec) -> None:
    garbage = bytes([0x00, 0xFD, 0x05, 0x00, 0x12, 0xFD, 0xFD, 0x33])
    (msg,) = follower.decode(garbage + _reply())
    assert isinstance(msg, RangeReply) and msg.src == 2
    assert follower.stats.frames_ok == 1
    assert follower.stats.garbage_bytes + follower.stats.truncated > 0


def test_valid_frame_after_truncated_frame_is_recovered(follower: AcousticCodec) -> None:
    packet = _reply(src=3)[:9] + _reply(src=2)
    assert [msg.src for msg in follower.decode(packet)] == [2]
    assert _counters(follower) == {"frames_ok": 1, "truncated": 1}


def test_valid_frame_after_corrupted_frame_is_recovered(follower: AcousticCodec) -> None:
    bad = bytearray(_reply(src=3))
    bad[11] ^= 0x40
    packet = bytes(bad) + _reply(src=2) + b"\x01\x02"
    assert [msg.src for msg in follower.decode(packet)] == [2]
    assert _counters(follower) == {"frames_ok": 1, "bad_crc": 1, "garbage_bytes": 2}


def test_packets_are_parsed_independently(follower: AcousticCodec) -> None:
    f = _reply()
    assert follower.decode(f[:8]) == []
    assert follower.decode(f[8:]) == []  # no state carried over from the previous packet
    assert follower.decode(f) != []


def test_decode_accepts_bytes_like_and_never_raises(follower: AcousticCodec) -> None:
    assert len(follower.decode(bytearray(_reply(seq=1)))) == 1
    assert len(follower.decode(memoryview(_reply(seq=2)))) == 1
    assert follower.decode(b"") == []
    assert follower.decode(None) == []  # type: ignore[arg-type]


def test_crc_fallback_matches_pymavlink() -> None:
    from pymavlink.generator.mavcrc import x25crc_slow

    data = bytes(range(40)) * 3
    assert mm._crc_py(data) == x25crc_slow(data).crc


# ---------------------------------------------------------------- properties


_SRC = st.sampled_from([2, 3])
_U8 = st.integers(0, 255)
_MESSAGES = st.one_of(
    st.builds(RangePing, _SRC, _U8, _U8),
    st.builds(lambda s, t, q, h: RangeReply(s, t, q, byte_to_heading(h)), _SRC, _U8, _U8, _U8),
)


@st.composite
def _valid_frames(draw: st.DrawFn) -> bytes:
    msg = draw(_MESSAGES)
    codec = AcousticCodec(msg.src, [1])
    codec._tx_seq = draw(_U8)
    return codec.encode(msg)


@PROPERTY
@given(st.binary(max_size=80))
def test_random_bytes_never_raise_nor_yield(data: bytes) -> None:
    c = AcousticCodec(1, [2, 3])
    assert c.decode(data) == []
    assert c.stats.internal_errors == 0


@PROPERTY
@given(_valid_frames(), st.data())
def test_bit_flips_never_yield_a_message(frame: bytes, data: st.DataObject) -> None:
    n_flips = data.draw(st.integers(1, 8))
    bits = data.draw(
        st.lists(
            st.integers(0, 8 * len(frame) - 1), min_size=n_flips, max_size=n_flips, unique=True
        )
    )
    buf = bytearray(frame)
    for b in bits:
        buf[b >> 3] ^= 1 << (b & 7)
    c = AcousticCodec(1, [2, 3])
    assert c.decode(bytes(buf)) == []
    assert c.stats.internal_errors == 0
    assert c.stats.frames_ok == 0


@PROPERTY
@given(_valid_frames())
def test_every_single_bit_flip_is_caught(frame: bytes) -> None:
    for bit in range(8 * len(frame)):
        buf = bytearray(frame)
        buf[bit >> 3] ^= 1 << (bit & 7)
        assert AcousticCodec(1, [2, 3]).decode(bytes(buf)) == []


@PROPERTY
@given(_valid_frames())
def test_truncations_never_yield_and_are_counted(frame: bytes) -> None:
    for n in range(1, len(frame)):
        c = AcousticCodec(1, [2, 3])
        assert c.decode(frame[:n]) == []
        assert c.stats.truncated == 1


@PROPERTY
@given(st.lists(st.one_of(_MESSAGES, st.binary(min_size=1, max_size=20)), max_size=6))
def test_valid_frames_are_recovered_from_any_concatenation(parts: list) -> None:
    senders = {2: AcousticCodec(2, [1]), 3: AcousticCodec(3, [1])}  # packet seqs all distinct
    packet, expected = b"", []
    for p in parts:
        if isinstance(p, bytes):
            packet += p
        else:
            packet += senders[p.src].encode(p)
            expected.append(p)
    c = AcousticCodec(1, [2, 3])
    assert c.decode(packet) == expected
    assert c.stats.frames_ok == len(expected)
    assert c.stats.internal_errors == 0
