"""MAVLink 2 message signing: key files, our own verifier of incoming frames, signed sending.

Why our own verifier. pymavlink's ``MAVLink.check_signature`` (generated into
``dialect/medusa.py``) records a *new* stream's timestamp before it checks the signature, so
one forged frame with a far-future timestamp on a stream not seen yet makes every later good
frame of that stream an "old timestamp" for ever; and it keeps its timestamps in memory only,
so a frame recorded before a restart is accepted again after it. :class:`FrameVerifier`
checks the signature first and records only what passed, and keeps the streams' timestamps
in a state file, rewritten atomically after each accepted frame. Sending is pymavlink's
(``mav.signing.sign_outgoing``): :func:`setup_signing` only chooses the first timestamp so
that it never goes back across a restart.

Frame layout (MAVLink 2, REFERENCE.md section 6): 10 header bytes (``0xFD``, payload length,
incompat flags, compat flags, seq, sysid, compid, 3 bytes of message id), the payload
(trailing zeros truncated), 2 CRC bytes, then, when ``incompat_flags & 0x01``, 13 signature
bytes: link id (1), timestamp (6, little-endian, 10 us units since 2015-01-01 00:00 UTC),
signature (6) = the first 6 bytes of ``sha256(key + every byte of the frame before them)``.
A stream is ``(link id, sysid, compid)``; its timestamps must strictly increase.

A signed frame stamped more than ``future_window`` (60 s, the MAVLink 2 signing guidance)
ahead of the receiver's clock is refused (:attr:`Verdict.FUTURE`) and never stored: one
frame from a sender whose clock is wrong cannot lock its stream out. A state file that
cannot be read is set aside (renamed ``*.corrupt-YYYYmmddTHHMMSS``, a warning) and the
receiver starts with the clock window alone (docs/security.md, why that is safe).

Key files: 64 hex characters (the 32-byte key) and a newline, mode 0600 (a key file that
group or others may read is refused, as ssh refuses such a private key), written by
:func:`write_key_file` (``medusa-monitor keygen``, ``medusa-sitl run``). One per vehicle
(``vehicle-N.key``: commands and parameter sets to it) and one for the fleet (``fleet.key``:
the leaders' radio).
"""

from __future__ import annotations

import enum
import hashlib
import hmac
import json
import logging
import os
import secrets
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from medusa_onboard.links.state_file import set_aside, write_atomic
from medusa_onboard.links.state_writer import BackgroundWriter

if TYPE_CHECKING:  # the vehicle config reads keys without importing pymavlink
    from medusa_onboard.dialect import medusa as mavlink

log = logging.getLogger(__name__)

KEY_LEN = 32
"""Bytes of a MAVLink 2 signing key."""
EPOCH_2015 = 1420070400.0
"""2015-01-01 00:00 UTC in Unix seconds: the origin of signing timestamps."""
UNITS_PER_S = 100_000
"""Signing timestamp units per second (10 us)."""
TIMESTAMP_MAX = 2**48 - 1
"""Largest signing timestamp (6 bytes)."""
FUTURE_WINDOW = 60.0
"""How far ahead of the receiver's clock a signed timestamp may be [s] (the MAVLink 2
signing guidance's one minute)."""
TX_SAVE_MARGIN = UNITS_PER_S
"""What :func:`save_tx_timestamp` saves beyond the next outgoing timestamp [10 us units]:
pymavlink adds 1 per frame, so up to this many frames may be signed between two saves
(1 s apart: 100 000 frames a second) and a restart still starts past every one of them,
even on a clock that is behind."""

_STX = 0xFD
_HEADER = 10
_CRC = 2
_SIG_BLOCK = 13  # link id, timestamp, signature
_IFLAG_SIGNED = 0x01


def generate_key() -> bytes:
    """A fresh random key (``secrets``: the OS's cryptographic generator)."""
    return secrets.token_bytes(KEY_LEN)


def write_key_file(path: Path, key: bytes | None = None, *, overwrite: bool = False) -> bytes:
    """Write ``key`` (default: a new one) to ``path`` as 64 hex characters and a newline,
    mode 0600 from its creation on; returns the key. FileExistsError if ``path`` exists and
    not ``overwrite``; ValueError for a key that is not :data:`KEY_LEN` bytes."""
    path = Path(path)
    key = generate_key() if key is None else bytes(key)
    if len(key) != KEY_LEN:
        raise ValueError(f"a signing key is {KEY_LEN} bytes, got {len(key)}")
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path}: key file exists (not overwritten)")
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)  # whatever the umask
        os.write(fd, (key.hex() + "\n").encode("ascii"))
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    return key


def read_key_file(path: Path) -> bytes:
    """The key in ``path``; ValueError naming the file and what is wrong with it (missing,
    unreadable, readable by group or others, not hex, not 32 bytes). Surrounding whitespace
    is ignored."""
    path = Path(path)
    try:
        mode = path.stat().st_mode & 0o777
        if mode & 0o077:
            raise ValueError(f"{path}: key file mode {mode:04o} lets other users read it: "
                             f"refused (chmod 600 {path})")
        text = path.read_text(encoding="ascii").strip()
    except FileNotFoundError:
        raise ValueError(f"{path}: key file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: cannot read the key file: {e}") from None
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise ValueError(f"{path}: not a key: expected {2 * KEY_LEN} hex characters") from None
    if len(key) != KEY_LEN:
        raise ValueError(f"{path}: key is {len(key)} bytes ({len(text)} hex characters), "
                         f"expected {KEY_LEN} ({2 * KEY_LEN} hex characters)")
    return key


def fleet_key_path(key_dir: Path) -> Path:
    """The leaders' radio key in a key folder."""
    return Path(key_dir) / "fleet.key"


def vehicle_key_path(key_dir: Path, sysid: int) -> Path:
    """Vehicle ``sysid``'s command key in a key folder."""
    return Path(key_dir) / f"vehicle-{sysid}.key"


def rx_state_path(folder: Path, link: str) -> Path:
    """The replay-protection state of a link's :class:`FrameVerifier` in ``folder``
    (``link``: the vehicle's name and the link, ``"leader2.radio"``, ``"leader2.gcs"``:
    the daemons of a SITL run share their log folder)."""
    return Path(folder) / f"{link}.rx-signing.json"


def tx_state_path(folder: Path, link: str) -> Path:
    """The last outgoing timestamp of a link's signer in ``folder`` (:func:`setup_signing`)."""
    return Path(folder) / f"{link}.tx-signing.json"


def unix_to_timestamp(t: float) -> int:
    """Unix time [s] -> signing timestamp [10 us since 2015-01-01], clamped to 0..2^48-1."""
    return min(TIMESTAMP_MAX, max(0, int((t - EPOCH_2015) * UNITS_PER_S)))


def frame_timestamp(frame: bytes) -> int | None:
    """The signing timestamp of a signed frame, None for any other bytes."""
    if len(frame) < _HEADER + _CRC + _SIG_BLOCK or frame[0] != _STX or not frame[2] & 1:
        return None
    return int.from_bytes(frame[-12:-6], "little")


class Verdict(enum.Enum):
    """What :meth:`FrameVerifier.check` found."""

    OK = "ok"  # signed with our key, newer than its stream's last frame
    UNSIGNED = "unsigned"  # a whole MAVLink 2 frame without a signature
    BAD_SIGNATURE = "bad_signature"  # signed, not with our key (or altered)
    REPLAY = "replay"  # good signature, timestamp not newer (or a new stream too old)
    FUTURE = "future"  # good signature, timestamp more than the future window ahead
    MALFORMED = "malformed"  # not one whole MAVLink 2 frame


@dataclass(slots=True)
class SigningStats:
    """Verdicts of a :class:`FrameVerifier`, one increment per frame checked."""

    ok: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    replay: int = 0
    future: int = 0
    malformed: int = 0


Stream = tuple[int, int, int]  # (link id, sysid, compid)


class FrameVerifier:
    """Checks incoming signed frames against one key, with replay protection that survives
    a restart (see the module docstring).

    ``state_file``: where the streams' last timestamps are kept (loaded now if it exists;
    one that is not a state file is set aside with a warning, :func:`set_aside`; stamps in
    it beyond the future window are dropped; None: in memory only).
    ``new_stream_window`` [s]: how far behind the clock, or behind the newest timestamp
    accepted, a stream not seen before may start. ``future_window`` [s]: how far ahead of
    the clock a timestamp may be. ``clock``: Unix time [s]. ``background``: the state file
    is rewritten from a thread (:class:`~medusa_onboard.links.state_writer.
    BackgroundWriter`: :meth:`check` does not wait for the disk; :meth:`close` at the end).
    """

    def __init__(self, key: bytes, state_file: Path | None = None, *,
                 new_stream_window: float = 60.0, future_window: float = FUTURE_WINDOW,
                 clock: Callable[[], float] = time.time, background: bool = False) -> None:
        if len(key) != KEY_LEN:
            raise ValueError(f"a signing key is {KEY_LEN} bytes, got {len(key)}")
        if not new_stream_window >= 0:
            raise ValueError(f"new_stream_window must be >= 0 s, got {new_stream_window}")
        if not future_window >= 0:
            raise ValueError(f"future_window must be >= 0 s, got {future_window}")
        self._key = bytes(key)
        self.state_file = None if state_file is None else Path(state_file)
        self._window = int(new_stream_window * UNITS_PER_S)
        self._future = int(future_window * UNITS_PER_S)
        self._clock = clock
        self.stats = SigningStats()
        self.streams: dict[Stream, int] = {}
        """Last accepted timestamp of each stream."""
        self.newest = 0
        """Newest timestamp accepted on any stream."""
        self.save_errors = 0
        """State file rewrites that failed (the frame was accepted all the same)."""
        self._writer = None if self.state_file is None or not background else (
            BackgroundWriter(self.state_file, on_error=self._save_failed))
        self.set_aside_as: Path | None = None
        """Where a corrupt state file was moved at start (None: none was)."""
        if self.state_file is not None and self.state_file.exists():
            try:
                self._load(self.state_file)
            except ValueError as e:
                self.set_aside_as = set_aside(self.state_file, str(e))

    # ------------------------------------------------------------------ checking
    def check(self, frame: bytes) -> Verdict:
        """The verdict on one whole MAVLink 2 frame (never raises); counted in ``stats``."""
        verdict = self._judge(frame)
        st = self.stats
        setattr(st, verdict.value, getattr(st, verdict.value) + 1)
        return verdict

    def _judge(self, frame: bytes) -> Verdict:
        try:
            frame = bytes(frame)
        except (TypeError, ValueError):
            return Verdict.MALFORMED
        n = len(frame)
        if n < _HEADER + _CRC or frame[0] != _STX:
            return Verdict.MALFORMED
        flags = frame[2]
        if flags & ~_IFLAG_SIGNED:
            return Verdict.MALFORMED  # incompatibility flags we do not know
        size = _HEADER + frame[1] + _CRC
        if not flags & _IFLAG_SIGNED:
            return Verdict.UNSIGNED if n == size else Verdict.MALFORMED
        if n != size + _SIG_BLOCK:
            return Verdict.MALFORMED
        expected = hashlib.sha256(self._key + frame[:-6]).digest()[:6]
        if not hmac.compare_digest(expected, frame[-6:]):
            return Verdict.BAD_SIGNATURE
        # only now, with the signature good, does the timestamp count
        stamp = int.from_bytes(frame[-12:-6], "little")
        now = unix_to_timestamp(self._clock())
        if stamp > now + self._future:  # a wrong clock or a forgery: never stored
            return Verdict.FUTURE
        stream = (frame[-13], frame[5], frame[6])
        last = self.streams.get(stream)
        if last is not None:
            if stamp <= last:
                return Verdict.REPLAY
        else:
            # a "new" stream older than anything current: behind the clock and behind
            # the newest stamp accepted (when there is one) by more than the window
            if stamp + self._window < now and (
                    not self.streams or stamp + self._window < self.newest):
                return Verdict.REPLAY
        self.streams[stream] = stamp
        self.newest = max(self.newest, stamp)
        self._save()
        return Verdict.OK

    # ------------------------------------------------------------------ state file
    def _load(self, path: Path) -> None:
        try:
            data = json.loads(path.read_text())
            streams = {}
            for row in data["streams"]:
                link_id, sysid, compid, stamp = (int(v) for v in row)
                if not (0 <= link_id <= 255 and 0 <= sysid <= 255 and 0 <= compid <= 255
                        and 0 <= stamp <= TIMESTAMP_MAX):
                    raise ValueError(f"value out of range in {row}")
                streams[(link_id, sysid, compid)] = stamp
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise ValueError(f"{path}: not a signing state file: {e}") from None
        limit = unix_to_timestamp(self._clock()) + self._future
        ahead = {k: v for k, v in streams.items() if v > limit}
        if ahead:  # stored before the future window existed, or the clock went back
            log.warning("%s: %d stream(s) stamped beyond the future window dropped: %s",
                        path, len(ahead), sorted(ahead),
                        extra={"event": "security", "what": "signing state",
                               "file": str(path), "dropped": [list(k) for k in ahead]})
        self.streams = {k: v for k, v in streams.items() if k not in ahead}
        self.newest = max(self.streams.values(), default=0)

    def _save(self) -> None:
        if self.state_file is None:
            return
        rows = [[*k, v] for k, v in sorted(self.streams.items())]
        text = json.dumps({"streams": rows}) + "\n"
        if self._writer is not None:
            self._writer.submit(text)
            return
        try:
            write_atomic(self.state_file, text)
        except OSError as e:
            self._save_failed(e)

    def _save_failed(self, _: OSError) -> None:
        self.save_errors += 1

    def close(self, timeout: float = 5.0) -> bool:
        """Wait (at most ``timeout`` [s]) until the state file holds every accepted stamp
        (a background writer's last rewrite); False if it did not finish."""
        return True if self._writer is None else self._writer.close(timeout)


# ---------------------------------------------------------------------- sending
def _saved_tx_timestamp(state_file: Path) -> int:
    """The timestamp saved by :func:`save_tx_timestamp` (0 if none); ValueError naming the
    file if it is not one."""
    try:
        data = json.loads(state_file.read_text())
        stamp = int(data["timestamp"])
    except FileNotFoundError:
        return 0
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{state_file}: not a signing timestamp file: {e}") from None
    if not 0 <= stamp <= TIMESTAMP_MAX:
        raise ValueError(f"{state_file}: timestamp {stamp} out of range")
    return stamp


def setup_signing(mav: mavlink.MAVLink, key: bytes, link_id: int,
                  state_file: Path | None = None, *,
                  clock: Callable[[], float] = time.time) -> None:
    """Sign every frame ``mav`` packs from now on with ``key`` on link ``link_id`` (0..255),
    the first timestamp max(now, the one saved in ``state_file`` + 1), so a restart never
    sends a timestamp a receiver has seen. pymavlink adds 1 per frame;
    :func:`save_tx_timestamp` moves it up to the clock and saves it."""
    if len(key) != KEY_LEN:
        raise ValueError(f"a signing key is {KEY_LEN} bytes, got {len(key)}")
    if not 0 <= link_id <= 255:
        raise ValueError(f"link_id must be in 0..255, got {link_id}")
    start = unix_to_timestamp(clock())
    if state_file is not None:
        try:
            saved = _saved_tx_timestamp(Path(state_file))
        except ValueError as e:
            set_aside(Path(state_file), str(e), clock=clock)
            saved = 0
        start = max(start, saved + 1)
    mav.signing.secret_key = bytes(key)
    mav.signing.link_id = link_id
    mav.signing.timestamp = start
    mav.signing.sign_outgoing = True
    if state_file is not None:
        save_tx_timestamp(mav, Path(state_file), clock=clock)


def save_tx_timestamp(mav: mavlink.MAVLink, state_file: Path, *,
                      clock: Callable[[], float] = time.time) -> bool:
    """Move ``mav``'s next signing timestamp up to the clock if it is behind, and save it
    plus :data:`TX_SAVE_MARGIN` atomically in ``state_file`` (call it about once a second: a
    restart then starts past every frame sent before it). Returns False if the file could
    not be written (never raises OSError)."""
    mav.signing.timestamp = max(mav.signing.timestamp, unix_to_timestamp(clock()))
    promise = min(TIMESTAMP_MAX, mav.signing.timestamp + TX_SAVE_MARGIN)
    try:
        write_atomic(Path(state_file), json.dumps({"timestamp": promise}) + "\n")
    except OSError:
        return False
    return True


def signature_block(link_id: int, timestamp: int) -> bytes:
    """The 7 bytes before a signature: link id and 6-byte timestamp (for tests and tools
    that sign by hand, e.g. a forged frame)."""
    return struct.pack("<BQ", link_id, timestamp)[:7]
