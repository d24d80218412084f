"""The daemon's log files: MAVLink ``.tlog``, JSON-lines event log, CSV tables.

:class:`RunLogs` holds one run's files in ``--log-dir``: ``NAME.tlog`` (every MAVLink frame
sent or received on the acoustic, radio and GCS links), ``NAME.log`` (JSON lines, one
object per event: ``start``, ``config``, ``link`` up/down, ``error``, ``stop``, and records
from the drivers) and, for a follower, ``estimates.csv`` (every tick) and ``ranges.csv``
(every range, accepted or not; another follower than the fleet's first, in the same
folder: ``estimates_<id>.csv``, ``ranges_<id>.csv``, :mod:`medusa_onboard.roles.log_names`),
and ``NAME.modes.csv`` (every mode change of the role core: t, sysid, mode, reason; also a
``mode`` event of the JSON log); start, stop, link and mode
events and every warning also go to stderr as ``medusa-onboard[NAME] LEVEL: message``.
Every daemon module logs as :data:`DAEMON_LOGGER`.

``.tlog`` (the QGroundControl / MAVProxy telemetry log): for each frame, an 8-byte
big-endian timestamp [us since the Unix epoch, wall clock], then the raw MAVLink frame.
There is no record length: a reader takes the frame's length from its header (MAVLink 2:
12 + payload length, + 13 when signed; MAVLink 1: 8 + payload length). ``mavlogdump.py``
reads it; the ``medusa`` messages decode with ``--dialect medusa`` once
``python -m medusa_onboard.dialect.install`` has put the dialect where pymavlink looks.

All writers append (a restarted daemon does not wipe its previous log) and buffer: nothing
is flushed per line. The daemon calls ``flush()`` from a periodic task (at least once a
second of wall time) and on stop, so a killed process loses at most its last second. A
killed process may leave a torn last line in a text log; the next run's first line starts
on a line of its own (:func:`_open_text_log`), so a reader loses only the torn line.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from medusa_onboard.links.tlog import (  # noqa: F401  (re-exported: the daemon's log API)
    AppendFile,
    TlogStats,
    TlogWriter,
    frame_length,
    read_tlog,
    unix_us,
)

DAEMON_LOGGER = "medusa_onboard.daemon"
"""Name of the daemon's logger (its records carry an ``event`` extra)."""


MODE_COLUMNS = ("t", "sysid", "mode", "reason")
"""Columns of ``NAME.modes.csv`` (the same as a SITL run's ``modes.csv``)."""


# ---------------------------------------------------------------------- files
# ---------------------------------------------------------------------- JSON lines
_RECORD_KEYS = frozenset(vars(logging.LogRecord("", 0, "", 0, "", (), None))) | {
    "message", "asctime", "taskName",
}


class JsonLinesHandler(logging.Handler):
    """A logging handler writing one JSON object per record, buffered (flushed by
    :meth:`flush`, which the daemon calls periodically, and by :meth:`close`).

    Object keys: ``time`` (Unix s, wall), ``level``, ``logger``, ``event`` (the record's
    ``event`` extra, default ``"log"``), ``msg``, every other ``extra`` field, and
    ``exc`` (the formatted traceback) when there is one. Values that JSON cannot hold are
    written with ``str``; non-finite floats as null.
    """

    def __init__(self, path: str | Path, level: int = logging.INFO) -> None:
        super().__init__(level)
        self.path = Path(path)
        self._f: IO[str] | None = _open_text_log(self.path, None, 64 * 1024)

    def format_record(self, record: logging.LogRecord) -> dict[str, Any]:
        obj: dict[str, Any] = {
            "time": round(record.created, 6),
            "level": record.levelname.lower(),
            "logger": record.name,
            "event": getattr(record, "event", "log"),
            "msg": record.getMessage(),
        }
        for k, v in record.__dict__.items():
            if k not in _RECORD_KEYS and k != "event":
                obj[k] = v
        if record.exc_info:
            obj["exc"] = "".join(traceback.format_exception(*record.exc_info))
        return obj

    def emit(self, record: logging.LogRecord) -> None:
        try:
            line = json.dumps(_jsonable(self.format_record(record)), default=str,
                              allow_nan=False)
            f = self._f
            if f is not None:
                f.write(line + "\n")
        except Exception:
            self.handleError(record)

    def flush(self) -> None:
        f = self._f
        if f is not None:
            f.flush()

    def close(self) -> None:
        f, self._f = self._f, None
        if f is not None:
            f.close()
        super().close()


def _jsonable(v: Any) -> Any:
    """``v`` with non-finite floats replaced by None (strict JSON), containers recursed."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    return v


# ---------------------------------------------------------------------- CSV
class CsvLog(AppendFile):
    """Append-only CSV table with a fixed header (written when the file is empty).

    Floats are written with ``repr`` (shortest string that reads back to the same
    double), booleans as 1/0, None as an empty field, a string holding a comma, quote or
    line break quoted as RFC 4180 says (a mode change's reason).
    """

    def __init__(self, path: str | Path, columns: Sequence[str]) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        self._f: IO[str] | None = _open_text_log(self.path, "", 64 * 1024)
        if self._f.tell() == 0:
            self._f.write(",".join(self.columns) + "\n")
        self.rows = 0

    def write(self, row: Sequence[Any]) -> None:
        if len(row) != len(self.columns):
            raise ValueError(f"{self.path.name}: {len(row)} values for {len(self.columns)} "
                             "columns")
        f = self._f
        if f is None:
            return
        f.write(",".join(_cell(v) for v in row) + "\n")
        self.rows += 1


def _open_text_log(path: Path, newline: str | None, buffering: int) -> IO[str]:
    """``path`` opened to append text; when it ends in a torn line (the process that wrote
    it was killed mid-line), a newline is written first, so appended lines stay whole."""
    f = path.open("a", encoding="utf-8", newline=newline, buffering=buffering)
    if f.tell() > 0:
        with path.open("rb") as r:
            r.seek(-1, 2)
            if r.read(1) != b"\n":
                f.write("\n")
    return f


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return repr(v)
    text = str(v)
    if any(c in text for c in ',"\r\n'):
        return '"' + text.replace('"', '""') + '"'
    return text


# ---------------------------------------------------------------------- one run's files
class _StderrFilter(logging.Filter):
    """Start, stop, link, mode and waiting events and everybody's warnings on stderr; the
    JSON log has everything."""

    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno >= logging.WARNING or (
            record.name == DAEMON_LOGGER
            and getattr(record, "event", "") in ("start", "stop", "link", "mode", "waiting")
        )


class RunLogs:
    """The log files of one daemon run (see the module docstring), appended.

    ``estimate_columns`` / ``range_columns``: the follower's CSV tables (None: not
    written, as for a leader), in the files ``tables`` names (estimates, ranges). Raises
    OSError if a file cannot be opened (none is left open then).
    """

    def __init__(self, log_dir: Path, name: str, estimate_columns: Sequence[str] | None = None,
                 range_columns: Sequence[str] | None = None,
                 tables: tuple[str, str] = ("estimates.csv", "ranges.csv")) -> None:
        log_dir.mkdir(parents=True, exist_ok=True)
        self.dir = log_dir
        self._open: list[TlogWriter | JsonLinesHandler | CsvLog] = []
        try:
            self.tlog = self._keep(TlogWriter(log_dir / f"{name}.tlog"))
            self.json = self._keep(JsonLinesHandler(log_dir / f"{name}.log"))
            self.estimates = (None if estimate_columns is None else
                              self._keep(CsvLog(log_dir / tables[0], estimate_columns)))
            self.ranges = (None if range_columns is None else
                           self._keep(CsvLog(log_dir / tables[1], range_columns)))
            self.modes = self._keep(CsvLog(log_dir / f"{name}.modes.csv", MODE_COLUMNS))
        except OSError:
            self.close()
            raise
        self.stderr = logging.StreamHandler(sys.stderr)
        self.stderr.setFormatter(logging.Formatter(f"medusa-onboard[{name}] %(levelname)s: "
                                                   "%(message)s"))
        self.stderr.addFilter(_StderrFilter())

    def _keep(self, obj: Any) -> Any:
        self._open.append(obj)
        return obj

    def attach(self) -> None:
        """Route every logger's INFO and above to the JSON log (and the filtered stderr)."""
        root = logging.getLogger()
        root.setLevel(logging.INFO)
        root.addHandler(self.json)
        root.addHandler(self.stderr)

    def flush(self) -> None:
        for f in self._open:
            f.flush()

    def close(self) -> None:
        """Detach from logging, flush and close every file (idempotent, never raises)."""
        root = logging.getLogger()
        for h in (getattr(self, "json", None), getattr(self, "stderr", None)):
            if h is not None and h in root.handlers:
                root.removeHandler(h)
        for f in self._open:
            with contextlib.suppress(Exception):
                f.flush()
                f.close()
        self._open = []
