"""CSV tables of a multi-process run, written as the run goes and read back after it died.

:class:`CsvAppender` is how the world writes ``truth.csv``: header once, rows appended and
handed to the kernel at least every ``period`` of wall time, always whole rows (each flush
is one ``write`` of complete lines), so a reader of the file of a SIGKILLed world sees every
row up to its last second and never half a row. The values are written as
:func:`sitl.results.outputs.write_csv` writes them (``%.9g``), so the file is the one the
in-process shell would write.

:func:`read_table` and :func:`read_modes` read the tables of the world and of the daemons
whatever happened to the processes: a missing or empty file is an empty table, and a line
that is not a whole row (a torn last line of a killed daemon, a second header) is skipped.
"""

from __future__ import annotations

import csv
import math
import os
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np


class CsvAppender:
    """``path`` (created, truncated) as a CSV table of float columns, appended row by row."""

    def __init__(self, path: Path, columns: Sequence[str], period: float = 0.5) -> None:
        self.path = path
        self.period = period  # [s, wall] longest time rows wait in memory
        self._fmt = ",".join(["%.9g"] * len(columns)) + "\n"
        self._fd: int | None = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._pending: list[str] = [",".join(columns) + "\n"]
        self._flushed = time.monotonic()
        self.rows = 0
        self.flush()

    def append(self, row: Sequence[float]) -> None:
        """One row (its values in column order); flushed when ``period`` has passed."""
        self._pending.append(self._fmt % tuple(row))
        self.rows += 1
        if time.monotonic() - self._flushed >= self.period:
            self.flush()

    def flush_due(self) -> None:
        """:meth:`flush` if ``period`` has passed since the last one (call it while no row
        comes, e.g. while the world waits for a vehicle)."""
        if time.monotonic() - self._flushed >= self.period:
            self.flush()

    def flush(self) -> None:
        """Hand every row waiting to the kernel, in one write of whole lines."""
        self._flushed = time.monotonic()
        if self._fd is None or not self._pending:
            return
        data = "".join(self._pending).encode("ascii")
        self._pending = []
        view = memoryview(data)
        try:
            while view:
                view = view[os.write(self._fd, view):]
        except OSError as e:  # name the file: os.write's error does not
            raise OSError(e.errno, e.strerror, str(self.path)) from None

    def close(self) -> None:
        if self._fd is not None:
            self.flush()
            os.close(self._fd)
            self._fd = None


def _whole_lines(path: Path) -> list[str]:
    """The lines of ``path`` that end in a newline (none when it does not exist)."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        return []
    lines = text.split("\n")
    return lines[:-1]  # the last piece is "" after a final newline, else a torn line


def read_table(path: Path, columns: Sequence[str]) -> np.ndarray:
    """The float table in ``path`` with ``columns`` (nan for a column the file lacks), from
    its whole rows: a line with the wrong number of fields or a value that is not a number
    is skipped (a torn line of a killed writer, a header written again)."""
    dtype = [(c, "f8") for c in columns]
    lines = _whole_lines(path)
    if not lines:
        return np.zeros(0, dtype=dtype)
    header = lines[0].split(",")
    rows: list[list[float]] = []
    for line in lines[1:]:
        cells = line.split(",")
        if len(cells) != len(header):
            continue
        try:
            rows.append([float(c) if c else math.nan for c in cells])
        except ValueError:
            continue
    out = np.zeros(len(rows), dtype=dtype)
    if rows:
        a = np.asarray(rows, dtype=float)
        for c in columns:
            out[c] = a[:, header.index(c)] if c in header else math.nan
    return out


def read_modes(path: Path) -> list[tuple[float, int, str, str]]:
    """Mode transitions (t [s], sysid, mode, reason) of a ``NAME.modes.csv`` written by a
    daemon (:data:`sitl.results.outputs.MODE_COLUMNS`); [] when it does not exist.
    Malformed rows are skipped."""
    lines = _whole_lines(path)
    out: list[tuple[float, int, str, str]] = []
    for row in csv.reader(lines[1:]):
        if len(row) != 4:
            continue
        try:
            out.append((float(row[0]), int(row[1]), row[2], row[3]))
        except ValueError:
            continue
    return out
