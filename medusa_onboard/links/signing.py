"""MAVLink 2 message signing checked by us (Contract 1 of issue 10).

MINIMAL STAND-IN written on branch h-gcs while h-sec writes the real module: exactly the
interface of the contract, so that the ground-station link can be built and tested against
it; h-sec's version replaces this file at merge.

Why not pymavlink's own check: it records a new stream's timestamp *before* checking the
signature (a forged frame with a far-future timestamp on a new stream makes every later
good frame fail as a replay), and it keeps no state across restarts.

Signature (MAVLink 2): 13 bytes after the CRC: link id (1), timestamp (6, little-endian,
10 us units since 2015-01-01 00:00 UTC), signature (6) = sha256(key + the frame up to and
including the timestamp)[:6]. A stream is (link id, system id, component id).
"""

from __future__ import annotations

import enum
import hashlib
import hmac
import json
import os
import secrets
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

KEY_LEN = 32
SIGNATURE_LEN = 13  # link id + timestamp + signature
_STX = 0xFD
_HEADER = 10
_CRC = 2
_EPOCH_2015 = 1420070400.0  # Unix time of 2015-01-01 00:00 UTC [s]
_UNITS = 100_000  # MAVLink signing timestamp units per second (10 us)


def mavlink_time(unix: float) -> int:
    """Unix time [s] -> MAVLink signing timestamp (10 us since 2015-01-01 UTC)."""
    return int((unix - _EPOCH_2015) * _UNITS)


def generate_key() -> bytes:
    """A fresh random 32-byte key."""
    return secrets.token_bytes(KEY_LEN)


def write_key_file(path: Path, key: bytes | None = None, *, overwrite: bool = False) -> bytes:
    """Write ``key`` (default: a fresh one) as 64 hex characters and a newline, mode 0600;
    FileExistsError unless ``overwrite``. Returns the key."""
    path = Path(path)
    key = generate_key() if key is None else key
    if len(key) != KEY_LEN:
        raise ValueError(f"a key has {KEY_LEN} bytes, got {len(key)}")
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
    fd = os.open(path, flags, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    os.chmod(path, 0o600)
    return key


def read_key_file(path: Path) -> bytes:
    """The key in ``path``; ValueError naming the file and what is wrong."""
    path = Path(path)
    try:
        text = path.read_text().strip()
    except OSError as e:
        raise ValueError(f"{path}: cannot read the key file: {e.strerror or e}") from None
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise ValueError(f"{path}: not a key: expected {2 * KEY_LEN} hex characters") from None
    if len(key) != KEY_LEN:
        raise ValueError(f"{path}: not a key: expected {2 * KEY_LEN} hex characters, "
                         f"got {len(text)}")
    return key


def fleet_key_path(key_dir: Path) -> Path:
    return Path(key_dir) / "fleet.key"


def vehicle_key_path(key_dir: Path, sysid: int) -> Path:
    return Path(key_dir) / f"vehicle-{sysid}.key"


class Verdict(enum.Enum):
    OK = "ok"
    UNSIGNED = "unsigned"
    BAD_SIGNATURE = "bad_signature"
    REPLAY = "replay"
    MALFORMED = "malformed"


@dataclass
class SigningStats:
    ok: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    replay: int = 0
    malformed: int = 0


class FrameVerifier:
    """Checks whole MAVLink 2 frames against ``key``: signature first, then the stream's
    last timestamp (strictly newer: OK, recorded, ``state_file`` rewritten atomically). A
    new stream is accepted when its timestamp is at most ``new_stream_window`` s behind
    the later of now (``clock``, Unix seconds) and the newest timestamp seen. The state
    file, when it exists, is loaded at construction: a replay across restarts fails."""

    def __init__(self, key: bytes, state_file: Path | None = None, *,
                 new_stream_window: float = 60.0,
                 clock: Callable[[], float] = time.time) -> None:
        if len(key) != KEY_LEN:
            raise ValueError(f"a key has {KEY_LEN} bytes, got {len(key)}")
        self._key = bytes(key)
        self.state_file = None if state_file is None else Path(state_file)
        self._window = int(new_stream_window * _UNITS)
        self._clock = clock
        self._streams: dict[tuple[int, int, int], int] = {}
        self.stats = SigningStats()
        if self.state_file is not None and self.state_file.exists():
            self._load()

    def _load(self) -> None:
        assert self.state_file is not None
        try:
            data = json.loads(self.state_file.read_text())
            for link, sysid, compid, ts in data["streams"]:
                self._streams[(int(link), int(sysid), int(compid))] = int(ts)
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise ValueError(f"{self.state_file}: unreadable signing state: {e}") from None

    def _save(self) -> None:
        if self.state_file is None:
            return
        data = {"streams": [[*k, v] for k, v in sorted(self._streams.items())]}
        tmp = self.state_file.with_name(self.state_file.name + ".tmp")
        with tmp.open("w") as f:
            json.dump(data, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.state_file)

    def check(self, frame: bytes) -> Verdict:
        v = self._check(bytes(frame))
        setattr(self.stats, v.value, getattr(self.stats, v.value) + 1)
        return v

    def _check(self, frame: bytes) -> Verdict:
        if len(frame) < _HEADER + _CRC or frame[0] != _STX:
            return Verdict.MALFORMED
        if not frame[2] & 0x01:
            return Verdict.UNSIGNED
        if len(frame) != _HEADER + frame[1] + _CRC + SIGNATURE_LEN:
            return Verdict.MALFORMED
        sig = hashlib.sha256(self._key + frame[:-6]).digest()[:6]
        if not hmac.compare_digest(sig, frame[-6:]):
            return Verdict.BAD_SIGNATURE
        ts = int.from_bytes(frame[-12:-6], "little")
        stream = (frame[-13], frame[5], frame[6])
        last = self._streams.get(stream)
        if last is not None:
            if ts <= last:
                return Verdict.REPLAY
        else:
            newest = max(self._streams.values(), default=0)
            if ts < max(mavlink_time(self._clock()), newest) - self._window:
                return Verdict.REPLAY
        self._streams[stream] = ts
        self._save()
        return Verdict.OK


def setup_signing(mav, key: bytes, link_id: int, state_file: Path | None = None) -> None:
    """Sign the outgoing frames of ``mav`` (pymavlink MAVLink), timestamps from max(now,
    the last one saved in ``state_file`` + 1)."""
    ts = mavlink_time(time.time())
    if state_file is not None and Path(state_file).exists():
        try:
            ts = max(ts, int(json.loads(Path(state_file).read_text())["tx"]) + 1)
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise ValueError(f"{state_file}: unreadable signing state: {e}") from None
    mav.signing.secret_key = bytes(key)
    mav.signing.link_id = link_id
    mav.signing.timestamp = ts
    mav.signing.sign_outgoing = True


def save_tx_timestamp(mav, state_file: Path) -> None:
    """Save ``mav``'s next outgoing timestamp to ``state_file`` (atomically)."""
    state_file = Path(state_file)
    tmp = state_file.with_name(state_file.name + ".tmp")
    with tmp.open("w") as f:
        json.dump({"tx": mav.signing.timestamp}, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, state_file)


__all__ = ["KEY_LEN", "FrameVerifier", "SigningStats", "Verdict", "fleet_key_path",
           "generate_key", "read_key_file", "save_tx_timestamp", "setup_signing",
           "vehicle_key_path", "write_key_file"]
