"""State files of the links: written atomically, set aside when they cannot be read.

:func:`write_atomic` writes a small text file so that a reader, or the next start after a
crash, sees the old file or the new one, never a torn one. :func:`set_aside` moves a file
that cannot be read out of the way (``NAME.corrupt-YYYYmmddTHHMMSS``, kept for a
post-mortem, never read again) with a warning, so the link starts as without it.
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections.abc import Callable
from pathlib import Path

log = logging.getLogger(__name__)


def set_aside(path: Path, why: str, *, clock: Callable[[], float] = time.time) -> Path:
    """Rename an unreadable state file to ``NAME.corrupt-YYYYmmddTHHMMSS`` beside it (kept
    for a post-mortem, never read again) and log a warning naming both; returns the new
    path. The caller starts as without a file. Raises OSError if it cannot be renamed."""
    stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime(clock()))
    dest = path.with_name(f"{path.name}.corrupt-{stamp}")
    os.replace(path, dest)
    log.warning("%s; set aside as %s, starting with the clock window", why, dest.name,
                extra={"event": "security", "what": "signing state", "file": str(path),
                       "set_aside": str(dest), "reason": why})
    return dest


def write_atomic(path: Path, text: str) -> None:
    """``text`` into ``path``: a temporary file beside it, fsync, os.replace (a reader, or
    the next start after a crash, sees the old file or the new one, never a torn one)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.write(fd, text.encode("ascii"))
        os.fsync(fd)
    finally:
        os.close(fd)
    try:
        os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
