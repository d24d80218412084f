"""Writing a run folder: mission.toml, metrics.json, truth.csv, estimates.csv, ranges.csv,
modes.csv, figures.

``mission.toml`` is the resolved mission (``extends`` chain merged, seed written out,
:meth:`sitl.mission.LoadedMission.resolved_toml`): ``medusa-sitl simulate OUT/mission.toml``
reproduces the run from its folder alone, and ``medusa-sitl run`` hands that very file to
the world and the daemons.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sitl.mission import LoadedMission

if TYPE_CHECKING:
    from sitl.results.scoring import RunResult

EXIT_OUTPUT = 5
"""Exit code of ``medusa-sitl`` when a file of the run folder could not be written (disk
full, read-only): the one line on stderr names the process and the file."""
MISSION_FILE = "mission.toml"
MODES_FILE = "modes.csv"
MODE_COLUMNS = ("t", "sysid", "mode", "reason")
"""Columns of ``modes.csv``: one row per mode transition of a vehicle, time [s], system id,
the new mode (``medusa_onboard.roles.modes.Mode`` value) and why; the first row of a
vehicle is its initial mode."""


class OutputError(Exception):
    """A file of the run folder that could not be written: ``who`` (the process), the
    ``path`` and the reason (``No space left on device``)."""

    def __init__(self, path: Path | str, reason: str, who: str = "medusa-sitl") -> None:
        self.path, self.reason, self.who = Path(path), reason, who
        super().__init__(f"{who}: cannot write {path}: {reason}")


def write_text(path: Path, text: str, encoding: str = "utf-8") -> None:
    """``path.write_text(text)``; an OSError (also one raised by the final write of a
    full disk, which names no file) becomes :class:`OutputError` naming ``path``."""
    try:
        path.write_text(text, encoding=encoding)
    except OSError as e:
        raise OutputError(path, e.strerror or str(e)) from None


def write_csv(path: Path, table: np.ndarray) -> None:
    """A structured array as CSV: header of field names, ``%.9g`` values (what
    ``np.savetxt(..., fmt="%.9g")`` writes, byte for byte, formatted in one pass)."""
    names = table.dtype.names
    row = ",".join(["%.9g"] * len(names)) + "\n"
    write_text(path, ",".join(names) + "\n" + "".join(row % r for r in table.tolist()),
               encoding="ascii")


ModeRow = tuple[float, int, str, str]


def time_order(rows: Iterable[ModeRow]) -> list[ModeRow]:
    """Mode transitions in time order; at the same time by system id, then as given (the
    order of one vehicle's transitions within a tick is kept)."""
    return sorted(rows, key=lambda r: (r[0], r[1]))


def write_modes(path: Path, rows: Sequence[ModeRow]) -> None:
    """Mode transitions as CSV (:data:`MODE_COLUMNS`) in time order (:func:`time_order`),
    the time as ``%.9g``; a reason holding a comma is quoted."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(MODE_COLUMNS)
    w.writerows((f"{t:.9g}", sysid, mode, reason) for t, sysid, mode, reason in time_order(rows))
    write_text(path, buf.getvalue())


def write_mission(lm: LoadedMission, out: Path) -> Path:
    """Write the resolved mission into ``out`` (created if needed); return its path."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(out, e.strerror or str(e)) from None
    path = out / MISSION_FILE
    write_text(path, lm.resolved_toml())
    return path


def write_run(res: RunResult, lm: LoadedMission, out: Path, figures: bool = True) -> None:
    """Write every output of a run into ``out`` (created if needed)."""
    write_mission(lm, out)
    m = lm.mission
    write_text(out / "metrics.json", json.dumps(res.metrics, indent=2, sort_keys=True) + "\n")
    write_csv(out / "truth.csv", res.truth)
    write_csv(out / "estimates.csv", res.estimates)
    write_csv(out / "ranges.csv", res.ranges)
    write_modes(out / MODES_FILE, res.modes)
    if figures:
        from sitl.results.figures import write_figures  # matplotlib only where figures are drawn
        from sitl.results.fleet import paper_result
        from sitl.results.fleet_figures import is_fleet, write_fleet_figures

        plan = lm.plan
        try:
            if is_fleet(res):
                slots = {i: plan.followers[i].slot for i in plan.follower_ids}
                write_fleet_figures(res, slots, plan.leader_ids, m.formation.d, m.settle_time,
                                    out, m.name)
            else:  # the figures read the paper's ids: the follower 1, the leaders 2 and 3
                write_figures(paper_result(res, plan.follower_ids[0], plan.leader_ids),
                              m.formation.d, m.settle_time, out, m.name)
        except OSError as e:
            raise OutputError(e.filename or out, e.strerror or str(e)) from None
