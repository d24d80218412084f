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
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sitl.mission import LoadedMission

if TYPE_CHECKING:
    from sitl.results.scoring import RunResult

MISSION_FILE = "mission.toml"
MODES_FILE = "modes.csv"
MODE_COLUMNS = ("t", "sysid", "mode", "reason")
"""Columns of ``modes.csv``: one row per mode transition of a vehicle, time [s], system id,
the new mode (``medusa_onboard.roles.modes.Mode`` value) and why; the first row of a
vehicle is its initial mode."""


def write_csv(path: Path, table: np.ndarray) -> None:
    """A structured array as CSV: header of field names, ``%.9g`` values (what
    ``np.savetxt(..., fmt="%.9g")`` writes, byte for byte, formatted in one pass)."""
    names = table.dtype.names
    row = ",".join(["%.9g"] * len(names)) + "\n"
    path.write_text(",".join(names) + "\n" + "".join(row % r for r in table.tolist()),
                    encoding="ascii")


def write_modes(path: Path, rows: Sequence[tuple[float, int, str, str]]) -> None:
    """Mode transitions as CSV (:data:`MODE_COLUMNS`), the time as ``%.9g``; a reason
    holding a comma is quoted."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(MODE_COLUMNS)
    w.writerows((f"{t:.9g}", sysid, mode, reason) for t, sysid, mode, reason in rows)
    path.write_text(buf.getvalue(), encoding="utf-8")


def write_mission(lm: LoadedMission, out: Path) -> Path:
    """Write the resolved mission into ``out`` (created if needed); return its path."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / MISSION_FILE
    path.write_text(lm.resolved_toml(), encoding="utf-8")
    return path


def write_run(res: RunResult, lm: LoadedMission, out: Path, figures: bool = True) -> None:
    """Write every output of a run into ``out`` (created if needed)."""
    write_mission(lm, out)
    m = lm.mission
    (out / "metrics.json").write_text(json.dumps(res.metrics, indent=2, sort_keys=True) + "\n")
    write_csv(out / "truth.csv", res.truth)
    write_csv(out / "estimates.csv", res.estimates)
    write_csv(out / "ranges.csv", res.ranges)
    write_modes(out / MODES_FILE, res.modes)
    if figures:
        from sitl.results.figures import write_figures  # matplotlib only where figures are drawn

        write_figures(res, m.formation.d, m.settle_time, out, m.name)
