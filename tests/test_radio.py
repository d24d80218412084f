"""Surface radio: MEDUSA_COORDINATION over UDP on loopback, round trips and bad input."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.radio import RadioLink, encode_coordination, time_to_usec
from medusa_onboard.links.vehicle.base import pack
from medusa_onboard.roles.core_io import RadioMessage


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pair(tap2: list | None = None) -> tuple[RadioLink, RadioLink]:
    p2, p3 = _free_port(), _free_port()
    a = RadioLink(2, ("127.0.0.1", p2), [("127.0.0.1", p3)], accept=(3,))
    b = RadioLink(3, ("127.0.0.1", p3), [("127.0.0.1", p2)], accept=(2,),
                  tap=None if tap2 is None else tap2.append)
    a.open()
    b.open()
    return a, b


def _ready(link: RadioLink, n: int, timeout: float = 2.0) -> list[RadioMessage]:
    out: list[RadioMessage] = []
    end = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < end:
        out += link.ready()
        time.sleep(0.001)
    return out


def test_messages_round_trip_in_order_with_float32_gamma_and_us_time() -> None:
    a, b = _pair()
    try:
        sent = [RadioMessage(src=2, gamma=g, t=t)
                for g, t in [(0.0, 0.1), (12.345678, 0.2), (-3.5, 1234.5678901), (1e4, 0.3)]]
        for m in sent:
            assert a.send(m) == 1
        got = _ready(b, len(sent))
    finally:
        a.close()
        b.close()
    assert [m.src for m in got] == [2, 2, 2, 2]
    assert [m.gamma for m in got] == [float(np.float32(m.gamma)) for m in sent]
    assert [m.t for m in got] == pytest.approx([m.t for m in sent], abs=5e-7)
    assert got[2].t == 1234.567890  # rounded to the microsecond
    assert b.stats.received == 4 and b.stats.malformed == 0 and b.stats.foreign == 0
    assert a.stats.sent == 4 and a.stats.datagrams_out == 4
    assert b.t_last_rx == pytest.approx(0.3)


def test_ready_is_non_blocking_and_empty_without_traffic() -> None:
    a, b = _pair()
    try:
        t0 = time.perf_counter()
        assert b.ready() == []
        assert time.perf_counter() - t0 < 0.05
    finally:
        a.close()
        b.close()


def test_malformed_foreign_and_echoed_frames_are_counted_and_dropped() -> None:
    taps: list[bytes] = []
    a, b = _pair(taps)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dst = b.local_address
    try:
        mav2 = mavlink.MAVLink(None, 2, 1)
        good = encode_coordination(mav2, RadioMessage(2, 5.0, 1.0))
        bad_crc = bytearray(good)
        bad_crc[-1] ^= 0xFF
        mav9 = mavlink.MAVLink(None, 9, 1)
        mav3 = mavlink.MAVLink(None, 3, 1)
        nan_frame = pack(mav2, mav2.medusa_coordination_encode(2_000_000, float("nan")))
        datagrams = [
            b"",  # empty
            b"\x01\x02\x03 not mavlink",  # garbage
            bytes(bad_crc),  # bad CRC
            good[:-4],  # truncated
            pack(mav2, mav2.heartbeat_encode(11, 8, 0, 0, 4)),  # another message
            encode_coordination(mav9, RadioMessage(9, 1.0, 1.0)),  # a system not accepted
            encode_coordination(mav3, RadioMessage(3, 1.0, 1.0)),  # our own sysid (echo)
            nan_frame,  # non-finite gamma
            b"junk" + good,  # garbage before a good frame: the frame still counts
        ]
        for d in datagrams:
            raw.sendto(d, dst)
        got = _ready(b, 1)
        time.sleep(0.05)
        got += b.ready()
    finally:
        raw.close()
        a.close()
        b.close()
    assert got == [RadioMessage(2, 5.0, 1.0)]
    st = b.stats
    assert st.datagrams_in == len(datagrams)
    assert st.malformed == 5  # empty, garbage, bad CRC, truncated, junk prefix
    assert st.foreign == 2 and st.own_echo == 1 and st.invalid == 1 and st.received == 1
    assert len(taps) == 5  # every valid frame received goes to the tlog tap


def test_send_refuses_what_it_cannot_encode_and_counts_socket_errors() -> None:
    link = RadioLink(2, ("127.0.0.1", 0), [("127.0.0.1", _free_port())])
    with pytest.raises(ValueError, match="src"):
        link.send(RadioMessage(3, 1.0, 1.0))
    with pytest.raises(ValueError, match="finite"):
        link.send(RadioMessage(2, float("inf"), 1.0))
    with pytest.raises(ValueError):
        time_to_usec(-1.0)
    assert link.send(RadioMessage(2, 1.0, 1.0)) == 0  # not open: counted, not raised
    assert link.stats.send_errors == 1


def test_every_peer_gets_each_message_and_the_tap_sees_the_frame() -> None:
    ports = [_free_port() for _ in range(2)]
    taps: list[bytes] = []
    sender = RadioLink(2, ("127.0.0.1", 0), [("127.0.0.1", p) for p in ports], tap=taps.append)
    rx = [RadioLink(i, ("127.0.0.1", p), [], accept=(2,)) for i, p in zip((3, 4), ports,
                                                                           strict=True)]
    for link in (sender, *rx):
        link.open()
    try:
        assert sender.send(RadioMessage(2, 42.0, 3.0)) == 2
        got = [_ready(r, 1) for r in rx]
    finally:
        for link in (sender, *rx):
            link.close()
    assert got == [[RadioMessage(2, 42.0, 3.0)]] * 2
    (frame,) = taps
    assert len(frame) == 24 and frame[0] == 0xFD
    msgid = frame[7] | frame[8] << 8 | frame[9] << 16
    assert msgid == mavlink.MAVLINK_MSG_ID_MEDUSA_COORDINATION == 43002


def test_open_fails_loudly_on_a_port_in_use() -> None:
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    try:
        link = RadioLink(2, busy.getsockname(), [])
        with pytest.raises(OSError):
            link.open()
        assert not link.is_open
    finally:
        busy.close()
