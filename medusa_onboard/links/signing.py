"""MAVLink 2 signing keys and outgoing signing (Contract 1 of issue 10, the part the ground
station needs).

This is the minimal subset of ``medusa_onboard/links/signing.py`` that ``medusa-monitor``
uses, written to Contract 1's signatures while the full module (``FrameVerifier``,
``Verdict``, ``SigningStats``, ``save_tx_timestamp``) is written in the h-sec branch; at the
merge that module replaces this one.

Keys are 32 random bytes stored as 64 hex characters and a newline, file mode 0600:
``DIR/fleet.key`` (the leaders' radio) and ``DIR/vehicle-N.key`` (the commands to vehicle N).
Signing timestamps are in MAVLink units: 10 us since 2015-01-01 00:00 UTC.
"""

from __future__ import annotations

import os
import secrets
import time
from pathlib import Path

from medusa_onboard.dialect import medusa as mavlink

KEY_LEN = 32
"""Bytes of a MAVLink 2 signing key."""
MAVLINK_EPOCH = 1420070400.0
"""2015-01-01 00:00 UTC [s since the Unix epoch]: the origin of signing timestamps."""


def generate_key() -> bytes:
    """A fresh random key (``secrets.token_bytes(32)``)."""
    return secrets.token_bytes(KEY_LEN)


def write_key_file(path: Path, key: bytes | None = None, *, overwrite: bool = False) -> bytes:
    """Write ``key`` (default: a fresh one) to ``path`` as 64 hex characters and a newline,
    mode 0600 from the start (never readable by others, even briefly); returns the key.

    Raises FileExistsError if ``path`` exists and not ``overwrite``, ValueError for a key
    that is not 32 bytes, OSError when the file cannot be written.
    """
    key = generate_key() if key is None else bytes(key)
    if len(key) != KEY_LEN:
        raise ValueError(f"a signing key is {KEY_LEN} bytes, got {len(key)}")
    path = Path(path)
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
    fd = os.open(path, flags, 0o600)
    try:
        os.fchmod(fd, 0o600)  # an overwritten file keeps its old mode otherwise
        os.write(fd, key.hex().encode() + b"\n")
    finally:
        os.close(fd)
    return key


def read_key_file(path: Path) -> bytes:
    """The key in ``path``. Raises ValueError naming the file and what is wrong (missing,
    unreadable, not 64 hex characters)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="ascii").strip()
    except FileNotFoundError:
        raise ValueError(f"{path}: no such key file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: cannot read the key file: {e}") from None
    if len(text) != 2 * KEY_LEN:
        raise ValueError(f"{path}: a key file holds {2 * KEY_LEN} hex characters, "
                         f"found {len(text)}")
    try:
        return bytes.fromhex(text)
    except ValueError:
        raise ValueError(f"{path}: the key is not hexadecimal") from None


def fleet_key_path(key_dir: Path) -> Path:
    """The leaders' radio key in ``key_dir``."""
    return Path(key_dir) / "fleet.key"


def vehicle_key_path(key_dir: Path, sysid: int) -> Path:
    """Vehicle ``sysid``'s command key in ``key_dir``."""
    return Path(key_dir) / f"vehicle-{sysid}.key"


def mavlink_now(clock=time.time) -> int:
    """``clock`` [Unix s] as a signing timestamp [10 us since 2015-01-01]."""
    return int((clock() - MAVLINK_EPOCH) * 100_000)


def _saved_timestamp(state_file: Path | None) -> int:
    if state_file is None:
        return 0
    try:
        return int(Path(state_file).read_text().strip())
    except (OSError, ValueError):
        return 0


def setup_signing(mav: mavlink.MAVLink, key: bytes, link_id: int,
                  state_file: Path | None = None) -> None:
    """Sign every frame ``mav`` packs from now on with ``key`` on link ``link_id``, the
    timestamp starting at max(now, the one saved in ``state_file`` + 1)."""
    if len(key) != KEY_LEN:
        raise ValueError(f"a signing key is {KEY_LEN} bytes, got {len(key)}")
    if not 0 <= link_id <= 255:
        raise ValueError(f"link_id must be in 0..255, got {link_id}")
    mav.signing.secret_key = bytes(key)
    mav.signing.link_id = link_id
    mav.signing.timestamp = max(mavlink_now(), _saved_timestamp(state_file) + 1)
    mav.signing.sign_outgoing = True
