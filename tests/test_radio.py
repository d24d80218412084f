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
    a.close()  # the test sends from a's address, b's peer
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    raw.bind(a.local)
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
    assert st.foreign == 1 and st.wrong_sysid == 1 and st.own_echo == 1
    assert st.invalid == 1 and st.received == 1 and st.not_peer == 0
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
    tx_addr = ("127.0.0.1", _free_port())
    sender = RadioLink(2, tx_addr, [("127.0.0.1", p) for p in ports], tap=taps.append)
    rx = [RadioLink(i, ("127.0.0.1", p), [tx_addr], accept=(2,))
          for i, p in zip((3, 4), ports, strict=True)]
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


# ---------------------------------------------------------------- peer filter and signing
FLEET = bytes(range(100, 132))
WRONG = bytes(range(32))


def _signed_pair(tmp_path, key2: bytes = FLEET, key3: bytes = FLEET,
                 state: str = "") -> tuple[RadioLink, RadioLink]:
    p2, p3 = _free_port(), _free_port()
    d = tmp_path / state if state else tmp_path
    a = RadioLink(2, ("127.0.0.1", p2), [("127.0.0.1", p3)], accept=(3,), key=key2,
                  rx_state=d / "2.rx.json", tx_state=d / "2.tx.json")
    b = RadioLink(3, ("127.0.0.1", p3), [("127.0.0.1", p2)], accept=(2,), key=key3,
                  rx_state=d / "3.rx.json", tx_state=d / "3.tx.json")
    a.open()
    b.open()
    return a, b


def _forged(sysid: int, key: bytes, timestamp: int, gamma: float, t: float) -> bytes:
    """A MEDUSA_COORDINATION frame signed by hand with ``key`` at ``timestamp``, link id
    ``sysid`` (what a leader's own frames carry)."""
    mav = mavlink.MAVLink(None, sysid, 1)
    mav.signing.secret_key = key
    mav.signing.link_id = sysid
    mav.signing.timestamp = timestamp
    mav.signing.sign_outgoing = True
    return encode_coordination(mav, RadioMessage(sysid, gamma, t))


def _drain(link: RadioLink, settle: float = 0.1) -> list[RadioMessage]:
    time.sleep(settle)
    return link.ready()


def test_datagrams_from_an_address_not_a_peer_are_dropped_and_counted() -> None:
    a, b = _pair()
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        mav2 = mavlink.MAVLink(None, 2, 1)
        stranger.sendto(encode_coordination(mav2, RadioMessage(2, 99.0, 5.0)), b.local_address)
        stranger.sendto(b"junk", b.local_address)
        a.send(RadioMessage(2, 1.0, 6.0))
        got = _ready(b, 1)
        got += _drain(b)
    finally:
        stranger.close()
        a.close()
        b.close()
    assert got == [RadioMessage(2, 1.0, 6.0)]
    assert b.stats.not_peer == 2 and b.stats.malformed == 0 and b.report()["not_peer"] == 2


def test_peers_given_by_host_name_are_resolved_at_open() -> None:
    p2, p3 = _free_port(), _free_port()
    a = RadioLink(2, ("127.0.0.1", p2), [("localhost", p3)])
    b = RadioLink(3, ("127.0.0.1", p3), [("localhost", p2)], accept=(2,))
    a.open()
    b.open()
    try:
        a.send(RadioMessage(2, 3.0, 1.0))
        assert _ready(b, 1) == [RadioMessage(2, 3.0, 1.0)]
    finally:
        a.close()
        b.close()
    bad = RadioLink(2, ("127.0.0.1", 0), [("no-such-host.invalid", 1)])
    with pytest.raises(ValueError, match="peer no-such-host.invalid:1: cannot be resolved"):
        bad.open()


def test_signed_links_round_trip_and_refuse_unsigned_wrong_key_and_replays(tmp_path) -> None:
    taps: list[bytes] = []
    a, b = _signed_pair(tmp_path)
    b.tap = taps.append
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        assert a.send(RadioMessage(2, 1.0, 1.0)) == 1
        got = _ready(b, 1)
        (frame,) = taps
        assert len(frame) == 37 and frame[2] & 0x01 and frame[-13] == 2  # link id = sysid
        a.close()  # from now on the test speaks from a's address
        raw.bind(a.local)
        mav2 = mavlink.MAVLink(None, 2, 1)
        raw.sendto(encode_coordination(mav2, RadioMessage(2, 50.0, 2.0)), b.local_address)
        raw.sendto(_forged(2, WRONG, 2**48 - 1, 60.0, 3.0), b.local_address)
        raw.sendto(frame, b.local_address)  # the good frame again
        got += _drain(b)
    finally:
        raw.close()
        a.close()
        b.close()
    assert got == [RadioMessage(2, 1.0, 1.0)]
    st = b.stats
    assert (st.signed_ok, st.unsigned, st.bad_signature, st.replay) == (1, 1, 1, 1)
    assert b.report()["signed"] is True


def _forged_between_restarts(a: RadioLink, b: RadioLink, frame: bytes) -> list[RadioMessage]:
    """Leader 2 (``a``) sends one message to ``b``, stops, and a forger on its address
    sends ``frame``: what ``b`` took."""
    a.send(RadioMessage(2, 1.0, 1.0))
    got = _ready(b, 1)
    a.close()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as forger:
        forger.bind(a.local)
        forger.sendto(frame, b.local_address)
        got += _drain(b)
    return got


def _restarted(a: RadioLink, tmp_path) -> RadioLink:
    """Leader 2's daemon restarted on the same address and signing state."""
    a2 = RadioLink(2, a.local, a.peers, accept=(3,), key=FLEET,
                   rx_state=tmp_path / "2.rx.json", tx_state=tmp_path / "2.tx.json")
    a2.open()
    return a2


def test_a_forged_far_future_frame_from_the_peer_address_blocks_nothing(tmp_path) -> None:
    """Wrong key, the largest timestamp, the other leader's sysid, from the peer's own
    address: refused, and the next good frame is taken."""
    a, b = _signed_pair(tmp_path)
    try:
        got = _forged_between_restarts(a, b, _forged(2, WRONG, 2**48 - 1, 1e6, 1e9))
        a2 = _restarted(a, tmp_path)  # its timestamps go on from the saved one
        a2.send(RadioMessage(2, 2.0, 2.0))
        got += _ready(b, 1)
        a2.close()
    finally:
        a.close()
        b.close()
    assert got == [RadioMessage(2, 1.0, 1.0), RadioMessage(2, 2.0, 2.0)]
    assert b.stats.bad_signature == 1 and b.stats.signed_ok == 2 and b.stats.replay == 0


def test_a_replay_after_the_receiver_restarts_is_refused(tmp_path) -> None:
    taps: list[bytes] = []
    a, b = _signed_pair(tmp_path)
    b.tap = taps.append
    try:
        a.send(RadioMessage(2, 1.0, 1.0))
        assert len(_ready(b, 1)) == 1
        b.close()
        b2 = RadioLink(3, b.local, b.peers, accept=(2,), key=FLEET,
                       rx_state=tmp_path / "3.rx.json", tx_state=tmp_path / "3.tx.json")
        b2.open()
        a.close()
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        raw.bind(a.local)
        raw.sendto(taps[0], b2.local_address)
        got = _drain(b2)
        raw.close()
        b2.close()
    finally:
        a.close()
        b.close()
    assert got == [] and b2.stats.replay == 1


def test_a_link_without_the_key_takes_nothing_from_a_signed_one(tmp_path) -> None:
    a, b = _signed_pair(tmp_path, key3=WRONG)
    try:
        a.send(RadioMessage(2, 1.0, 1.0))
        got = _drain(b, 0.2)
    finally:
        a.close()
        b.close()
    assert got == [] and b.stats.bad_signature == 1


def test_a_broken_radio_state_file_is_set_aside_and_the_link_opens(tmp_path) -> None:
    """Issue 16 item 7: a corrupt state file used to keep a restarted leader down."""
    (tmp_path / "3.rx.json").write_text("garbage")
    link = RadioLink(3, ("127.0.0.1", 0), [], key=FLEET, rx_state=tmp_path / "3.rx.json")
    link.open()
    try:
        assert link.verifier is not None and link.verifier.set_aside_as is not None
        assert link.verifier.set_aside_as.read_text() == "garbage"
    finally:
        link.close()


def test_a_signed_frame_a_day_ahead_is_refused_and_locks_nothing_out(tmp_path) -> None:
    """Issue 16 item 9 on the radio: a frame signed with the fleet key (a leader whose
    clock jumped, or a forger holding the key) stamped a day ahead: refused ``future`` and
    never stored, so leader 2's next frames on the right clock are taken (before: this one
    passed and 195 good frames were refused after it)."""
    from conftest import signing_now

    a, b = _signed_pair(tmp_path)
    try:
        got = _forged_between_restarts(a, b, _forged(2, FLEET, signing_now(86400.0), 50.0, 2.0))
        a2 = _restarted(a, tmp_path)
        for k in range(3):
            a2.send(RadioMessage(2, 2.0 + k, 2.0 + k))
        got += _ready(b, 3)
        a2.close()
    finally:
        a.close()
        b.close()
    assert [m.gamma for m in got] == [1.0, 2.0, 3.0, 4.0]
    assert b.stats.future == 1 and b.stats.signed_ok == 4 and b.stats.replay == 0
