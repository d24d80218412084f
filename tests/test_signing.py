"""MAVLink 2 signing (medusa_onboard.links.signing): key files, the verifier, the signer.

Frames are signed by pymavlink's own signer (``setup_signing`` on a dialect ``MAVLink``) or
by hand (:func:`_sign`, for forged timestamps), and checked by :class:`FrameVerifier`.
"""

from __future__ import annotations

import hashlib
import json
import stat
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.signing import (
    KEY_LEN,
    TX_SAVE_MARGIN,
    UNITS_PER_S,
    FrameVerifier,
    Verdict,
    fleet_key_path,
    frame_timestamp,
    generate_key,
    read_key_file,
    save_tx_timestamp,
    setup_signing,
    signature_block,
    unix_to_timestamp,
    vehicle_key_path,
    write_key_file,
)
from medusa_onboard.links.vehicle.base import pack

KEY = bytes(range(32))
OTHER = bytes(range(1, 33))
NOW = 1_800_000_000.0  # a fixed Unix time [s] (2027-01-15)


def _clock() -> float:
    return NOW


def _unsigned(sysid: int = 2, gamma: float = 1.0, t_us: int = 1_000_000) -> bytes:
    mav = mavlink.MAVLink(None, sysid, 1)
    return pack(mav, mav.medusa_coordination_encode(t_us, gamma))


def _sign(frame: bytes, key: bytes, timestamp: int, link_id: int = 0) -> bytes:
    """``frame`` (unsigned) signed by hand with ``key`` at ``timestamp``."""
    body = bytearray(frame)
    body[2] |= 0x01
    # the CRC covers the incompat flags: recompute it with the signing bit set
    crc = mavlink.x25crc(body[1:-2])
    crc.accumulate(bytes([mavlink.MAVLink_medusa_coordination_message.crc_extra]))
    body[-2:] = crc.crc.to_bytes(2, "little")
    body += signature_block(link_id, timestamp)
    return bytes(body) + hashlib.sha256(key + bytes(body)).digest()[:6]


def _now_ts() -> int:
    return unix_to_timestamp(NOW)


def test_a_good_frame_is_ok_and_its_stream_recorded() -> None:
    v = FrameVerifier(KEY, clock=_clock)
    f = _sign(_unsigned(), KEY, _now_ts())
    assert v.check(f) is Verdict.OK
    assert v.streams == {(0, 2, 1): _now_ts()}
    assert v.stats.ok == 1


def test_pymavlink_decodes_our_hand_signed_frame_with_the_key() -> None:
    """The hand signer used for forgeries below makes real frames: pymavlink, given the
    key, accepts them (so the verifier's refusals are about keys and stamps, not layout)."""
    rx = mavlink.MAVLink(None)
    rx.signing.secret_key = KEY
    msg = rx.decode(bytearray(_sign(_unsigned(gamma=7.0), KEY, _now_ts())))
    assert msg.gamma == 7.0 and msg._signed


def test_unsigned_and_wrong_key_frames_are_refused() -> None:
    v = FrameVerifier(KEY, clock=_clock)
    assert v.check(_unsigned()) is Verdict.UNSIGNED
    assert v.check(_sign(_unsigned(), OTHER, _now_ts())) is Verdict.BAD_SIGNATURE
    altered = bytearray(_sign(_unsigned(), KEY, _now_ts()))
    altered[12] ^= 0x01  # a payload byte
    assert v.check(bytes(altered)) is Verdict.BAD_SIGNATURE
    assert v.streams == {}
    assert (v.stats.unsigned, v.stats.bad_signature, v.stats.ok) == (1, 2, 0)


def test_the_same_frame_twice_is_a_replay() -> None:
    v = FrameVerifier(KEY, clock=_clock)
    f = _sign(_unsigned(), KEY, _now_ts())
    assert v.check(f) is Verdict.OK
    assert v.check(f) is Verdict.REPLAY
    older = _sign(_unsigned(gamma=2.0), KEY, _now_ts() - 1)
    assert v.check(older) is Verdict.REPLAY
    assert v.check(_sign(_unsigned(gamma=3.0), KEY, _now_ts() + 1)) is Verdict.OK
    assert v.stats.replay == 2


def test_a_replay_after_a_restart_is_refused(tmp_path: Path) -> None:
    state = tmp_path / "radio.rx-signing.json"
    f = _sign(_unsigned(), KEY, _now_ts())
    assert FrameVerifier(KEY, state, clock=_clock).check(f) is Verdict.OK
    assert json.loads(state.read_text()) == {"streams": [[0, 2, 1, _now_ts()]]}
    again = FrameVerifier(KEY, state, clock=_clock)  # the daemon started again
    assert again.check(f) is Verdict.REPLAY
    assert again.check(_sign(_unsigned(), KEY, _now_ts() + 5)) is Verdict.OK
    assert not list(tmp_path.glob(".*tmp"))  # the atomic rewrite left no temporary file


def test_a_forged_far_future_frame_does_not_block_the_next_good_one() -> None:
    """pymavlink's check_signature records a new stream's stamp before the signature; ours
    records only good frames."""
    v = FrameVerifier(KEY, clock=_clock)
    forged = _sign(_unsigned(), OTHER, 2**48 - 1)
    assert v.check(forged) is Verdict.BAD_SIGNATURE
    assert v.check(_sign(_unsigned(), KEY, _now_ts())) is Verdict.OK
    # the same on a stream already known
    assert v.check(_sign(_unsigned(), OTHER, _now_ts() + 10**9)) is Verdict.BAD_SIGNATURE
    assert v.check(_sign(_unsigned(), KEY, _now_ts() + 1)) is Verdict.OK


def test_pymavlink_own_check_is_blocked_by_that_forgery() -> None:
    """Why we verify ourselves: the same two frames through pymavlink's parser with the key
    set. If pymavlink is fixed, this test fails and the README's reason can be revisited."""
    fresh = mavlink.MAVLink(None)
    fresh.signing.secret_key = KEY
    assert fresh.decode(bytearray(_sign(_unsigned(), KEY, _now_ts())))._signed  # control
    rx = mavlink.MAVLink(None)
    rx.signing.secret_key = KEY
    with pytest.raises(mavlink.MAVError):
        rx.decode(bytearray(_sign(_unsigned(), OTHER, 2**48 - 1)))
    with pytest.raises(mavlink.MAVError):  # the good frame now fails as an "old timestamp"
        rx.decode(bytearray(_sign(_unsigned(), KEY, _now_ts())))


def test_a_correctly_signed_new_stream_with_an_old_timestamp_is_refused() -> None:
    v = FrameVerifier(KEY, new_stream_window=60.0, clock=_clock)
    old = _sign(_unsigned(), KEY, _now_ts() - 61 * UNITS_PER_S)
    assert v.check(old) is Verdict.REPLAY
    recent = _sign(_unsigned(), KEY, _now_ts() - 59 * UNITS_PER_S)
    assert v.check(recent) is Verdict.OK


def test_a_new_stream_behind_a_wrong_clock_is_taken_near_the_newest_seen(
        tmp_path: Path) -> None:
    """Our clock a day ahead (not set right): a new stream is refused while nothing is
    known, and taken within the window of the newest stamp accepted (here, before a
    restart)."""
    state = tmp_path / "rx.json"
    assert FrameVerifier(KEY, state, clock=_clock).check(
        _sign(_unsigned(sysid=2), KEY, _now_ts())) is Verdict.OK
    ahead = lambda: NOW + 86400.0  # noqa: E731
    new_stream = _sign(_unsigned(sysid=3), KEY, _now_ts() - 30 * UNITS_PER_S)
    assert FrameVerifier(KEY, clock=ahead).check(new_stream) is Verdict.REPLAY
    assert FrameVerifier(KEY, state, clock=ahead).check(new_stream) is Verdict.OK


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=300))
def test_garbage_is_malformed_or_refused_never_raises(data: bytes) -> None:
    v = FrameVerifier(KEY, clock=_clock)
    verdict = v.check(data)
    assert verdict is not Verdict.OK
    assert sum(getattr(v.stats, f) for f in ("ok", "unsigned", "bad_signature", "replay",
                                              "malformed")) == 1


@settings(max_examples=300, deadline=None)
@given(st.integers(min_value=0, max_value=60), st.data())
def test_a_truncated_or_extended_good_frame_is_malformed(cut: int, data: st.DataObject) -> None:
    good = _sign(_unsigned(), KEY, _now_ts())
    v = FrameVerifier(KEY, clock=_clock)
    if cut < len(good):
        assert v.check(good[:cut]) is Verdict.MALFORMED
    extra = data.draw(st.binary(min_size=1, max_size=8))
    assert v.check(good + extra) is Verdict.MALFORMED
    assert v.check(good) is Verdict.OK  # nothing recorded by the broken ones


def test_unknown_incompat_flags_are_malformed() -> None:
    f = bytearray(_sign(_unsigned(), KEY, _now_ts()))
    f[2] |= 0x02
    assert FrameVerifier(KEY, clock=_clock).check(bytes(f)) is Verdict.MALFORMED


def test_key_file_round_trip_with_mode_0600(tmp_path: Path) -> None:
    path = tmp_path / "fleet.key"
    key = write_key_file(path)
    assert len(key) == KEY_LEN and read_key_file(path) == key
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert path.read_text() == key.hex() + "\n"
    with pytest.raises(FileExistsError, match="fleet.key"):
        write_key_file(path)
    assert write_key_file(path, KEY, overwrite=True) == KEY
    assert read_key_file(path) == KEY
    assert generate_key() != generate_key()
    assert fleet_key_path(tmp_path) == path
    assert vehicle_key_path(tmp_path, 3) == tmp_path / "vehicle-3.key"
    with pytest.raises(ValueError, match="32 bytes"):
        write_key_file(tmp_path / "short.key", b"abc")


@pytest.mark.parametrize(
    ("text", "reason"),
    [("ab" * 31 + "\n", "31 bytes"), ("zz" * 32, "hex"), ("", "0 bytes"),
     ("ab" * 33, "33 bytes")],
)
def test_bad_key_files_name_the_file_and_the_problem(tmp_path: Path, text: str,
                                                     reason: str) -> None:
    path = tmp_path / "vehicle-1.key"
    path.write_text(text)
    path.chmod(0o600)
    with pytest.raises(ValueError, match=reason) as e:
        read_key_file(path)
    assert str(path) in str(e.value)


def test_a_missing_key_file_names_the_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="not found") as e:
        read_key_file(tmp_path / "nope.key")
    assert "nope.key" in str(e.value)


def test_a_broken_state_file_is_set_aside_and_the_clock_window_rules(tmp_path: Path) -> None:
    """A torn state file: renamed *.corrupt-TIMESTAMP (kept, never read again), the
    verifier starts empty; a frame older than the window is refused all the same, a new
    one is taken and stored in a fresh file."""
    state = tmp_path / "radio.rx-signing.json"
    state.write_text("{not json")
    v = FrameVerifier(KEY, state, clock=_clock)
    assert v.set_aside_as is not None and v.set_aside_as.read_text() == "{not json"
    assert v.set_aside_as.name.startswith("radio.rx-signing.json.corrupt-20")
    assert v.streams == {}
    old = _sign(_unsigned(), KEY, _now_ts() - 61 * UNITS_PER_S)
    assert v.check(old) is Verdict.REPLAY
    assert v.check(_sign(_unsigned(), KEY, _now_ts())) is Verdict.OK
    assert json.loads(state.read_text())["streams"] == [[0, 2, 1, _now_ts()]]


def test_a_stamp_beyond_the_future_window_is_refused_and_never_stored(tmp_path: Path) -> None:
    """A sender whose clock is 61 s ahead (or a forger with the key) is refused FUTURE;
    nothing is stored, so the stream's next frame on the right clock is taken: no lockout,
    not even across a restart."""
    state = tmp_path / "gcs.rx-signing.json"
    v = FrameVerifier(KEY, state, clock=_clock)
    ahead = _sign(_unsigned(), KEY, _now_ts() + 61 * UNITS_PER_S)
    assert v.check(ahead) is Verdict.FUTURE and v.stats.future == 1
    assert v.streams == {} and not state.exists()
    within = _sign(_unsigned(), KEY, _now_ts() + 59 * UNITS_PER_S)
    assert v.check(within) is Verdict.OK
    good = _sign(_unsigned(), KEY, _now_ts() + 59 * UNITS_PER_S + 1)
    assert FrameVerifier(KEY, state, clock=_clock).check(good) is Verdict.OK


def test_stored_stamps_beyond_the_future_window_are_dropped_at_load(tmp_path: Path) -> None:
    """A state file written before the window existed (or a clock gone back by more than
    the window): those streams are forgotten at start, with a warning, the others kept."""
    state = tmp_path / "gcs.rx-signing.json"
    far = _now_ts() + 86400 * UNITS_PER_S
    state.write_text(json.dumps({"streams": [[0, 255, 190, far], [0, 2, 1, _now_ts()]]}))
    v = FrameVerifier(KEY, state, clock=_clock)
    assert v.streams == {(0, 2, 1): _now_ts()}
    assert v.check(_sign(_unsigned(sysid=255), KEY, _now_ts())) is Verdict.OK


def test_a_key_file_others_may_read_is_refused_naming_it(tmp_path: Path) -> None:
    path = tmp_path / "vehicle-1.key"
    write_key_file(path)
    for mode in (0o644, 0o640, 0o604):
        path.chmod(mode)
        with pytest.raises(ValueError, match=f"mode {mode:04o}.*chmod 600") as e:
            read_key_file(path)
        assert str(path) in str(e.value)
    path.chmod(0o400)
    assert len(read_key_file(path)) == KEY_LEN


def test_a_corrupt_tx_state_file_is_set_aside_and_signing_starts_at_the_clock(
        tmp_path: Path) -> None:
    tx_state = tmp_path / "radio.tx-signing.json"
    tx_state.write_text("[]")
    mav = mavlink.MAVLink(None, 2, 1)
    setup_signing(mav, KEY, link_id=2, state_file=tx_state, clock=_clock)
    assert mav.signing.timestamp == _now_ts()
    assert len(list(tmp_path.glob("radio.tx-signing.json.corrupt-*"))) == 1
    assert json.loads(tx_state.read_text())["timestamp"] == _now_ts() + TX_SAVE_MARGIN


def test_pymavlink_signer_and_our_verifier_interoperate(tmp_path: Path) -> None:
    tx_state = tmp_path / "radio.tx-signing.json"
    mav = mavlink.MAVLink(None, 2, 1)
    setup_signing(mav, KEY, link_id=2, state_file=tx_state, clock=_clock)
    v = FrameVerifier(KEY, clock=_clock)
    frames = [pack(mav, mav.medusa_coordination_encode(i, float(i))) for i in range(5)]
    assert [v.check(f) for f in frames] == [Verdict.OK] * 5
    assert [frame_timestamp(f) for f in frames] == [_now_ts() + i for i in range(5)]
    assert v.streams == {(2, 2, 1): _now_ts() + 4}
    assert v.check(frames[2]) is Verdict.REPLAY
    assert FrameVerifier(OTHER, clock=_clock).check(frames[0]) is Verdict.BAD_SIGNATURE


def test_the_tx_timestamp_survives_a_restart_on_a_clock_that_went_back(tmp_path: Path) -> None:
    tx_state = tmp_path / "radio.tx-signing.json"
    v = FrameVerifier(KEY, tmp_path / "rx.json", clock=_clock)
    mav = mavlink.MAVLink(None, 2, 1)
    setup_signing(mav, KEY, 2, tx_state, clock=_clock)
    for i in range(3):
        assert v.check(pack(mav, mav.medusa_coordination_encode(i, 0.0))) is Verdict.OK
    assert save_tx_timestamp(mav, tx_state, clock=_clock)
    for i in range(3):  # sent after the last save, before the "crash"
        assert v.check(pack(mav, mav.medusa_coordination_encode(i, 0.0))) is Verdict.OK
    last = v.streams[(2, 2, 1)]
    # restart, and the host clock is now an hour behind
    mav2 = mavlink.MAVLink(None, 2, 1)
    setup_signing(mav2, KEY, 2, tx_state, clock=lambda: NOW - 3600.0)
    first = mav2.signing.timestamp
    assert first > last and first <= _now_ts() + 3 + TX_SAVE_MARGIN + 1
    v2 = FrameVerifier(KEY, tmp_path / "rx.json", clock=_clock)  # the receiver restarted too
    assert v2.check(pack(mav2, mav2.medusa_coordination_encode(9, 0.0))) is Verdict.OK


def test_save_moves_the_tx_timestamp_up_to_the_clock(tmp_path: Path) -> None:
    mav = mavlink.MAVLink(None, 2, 1)
    setup_signing(mav, KEY, 2, clock=_clock)
    assert mav.signing.timestamp == _now_ts()
    save_tx_timestamp(mav, tmp_path / "tx.json", clock=lambda: NOW + 10.0)
    assert mav.signing.timestamp == unix_to_timestamp(NOW + 10.0)
    saved = json.loads((tmp_path / "tx.json").read_text())["timestamp"]
    assert saved == mav.signing.timestamp + TX_SAVE_MARGIN
    assert not save_tx_timestamp(mav, tmp_path / "no" / "such" / "folder.json")
