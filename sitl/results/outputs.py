"""Writing a run folder: metrics.json, truth.csv, estimates.csv, ranges.csv, figures."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def write_csv(path: Path, table: np.ndarray) -> None:
    np.savetxt(path, table, delimiter=",", header=",".join(table.dtype.names), comments="",
               fmt="%.9g")


def write_run(res, lm, out: Path, figures: bool = True) -> None:
    """Write every output of a run into ``out`` (created if needed)."""
    out.mkdir(parents=True, exist_ok=True)
    m = lm.mission
    (out / "metrics.json").write_text(json.dumps(res.metrics, indent=2, sort_keys=True) + "\n")
    write_csv(out / "truth.csv", res.truth)
    write_csv(out / "estimates.csv", res.estimates)
    write_csv(out / "ranges.csv", res.ranges)
    (out / "mission.toml").write_bytes(lm.file.read_bytes())
    if figures:
        from sitl.results.figures import write_figures  # matplotlib only where figures are drawn

        write_figures(res, m.formation.d, m.settle_time, out, m.name)
