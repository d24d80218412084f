"""Plots of a campaign: each main metric against each swept numeric key, as PNG files.

``DIR/plot_<metric>_vs_<key>.png`` for every metric of
:data:`~sitl.campaign.report.MAIN_METRICS` and every swept key whose values are all numbers
(two or more of them): the mean over the seeds (solid) and the worst (dashed) at each value,
one colour per combination of the other swept keys (:func:`curves`; in a sweep of several
missions, one per mission, labelled ``mission = harsh``). Runs that could not run are left
out.
matplotlib is imported only here (this module is imported only to draw).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from sitl.campaign.grid import Param, Scalar, format_value, numeric_params  # noqa: E402
from sitl.campaign.report import MAIN_METRICS, UNITS, RunRecord, mean_and_worst  # noqa: E402

DPI = 110
LEGEND_INSIDE_MAX = 3
"""Up to this many combinations the legend sits inside the axes, beyond it to the right."""
Curve = dict[Scalar, list[RunRecord]]
"""One curve of a plot: the records at each value of the swept key on the x axis."""


def plot_file(out: Path, metric: str, key: str) -> Path:
    """Where the plot of ``metric`` against swept ``key`` goes."""
    return out / f"plot_{metric}_vs_{key}.png"


def curves(key: str, records: Sequence[RunRecord]) -> dict[str, Curve]:
    """The curves of the plots against swept ``key``: for each combination of the other
    swept keys (in grid order), its legend label (``mission = harsh, formation.d = 13.0``,
    or ``all runs``) and the records that ran at each value of ``key``."""
    out: dict[str, Curve] = {}
    for r in records:
        if not r.metrics:
            continue
        label = ", ".join(f"{k} = {format_value(v)}" for k, v in r.point.params
                          if k != key) or "all runs"
        out.setdefault(label, {}).setdefault(dict(r.point.params)[key], []).append(r)
    return out


def write_plots(out: Path, params: Sequence[Param], records: Sequence[RunRecord],
                title: str) -> list[Path]:
    """Draw every plot of the campaign into ``out``; return the files written."""
    written: list[Path] = []
    ran = [r for r in records if r.metrics]
    if not ran:  # nothing to draw
        return written
    for p in numeric_params(params):
        xs = sorted(set(p.values))
        lines = curves(p.key, ran)
        for metric in MAIN_METRICS:
            fig, ax = plt.subplots(figsize=(7.0, 4.2))
            for j, (label, at) in enumerate(lines.items()):
                stats = [mean_and_worst(metric, at.get(x, [])) for x in xs]
                mean = [s[0] if s else float("nan") for s in stats]
                worst = [s[1] if s else float("nan") for s in stats]
                color = f"C{j % 10}"
                ax.plot(xs, mean, "o-", color=color, label=f"{label}: mean")
                ax.plot(xs, worst, "s--", color=color, label=f"{label}: worst")
            ax.set_xlabel(p.key)
            ax.set_ylabel(f"{metric} [{UNITS.get(metric, 'm')}]")
            n_seeds = max((len(v) for at in lines.values() for v in at.values()), default=0)
            ax.set_title(f"{title}: {metric} vs {p.key} (up to {n_seeds} seeds per point)",
                         fontsize=9)
            ax.grid(alpha=0.3)
            if len(lines) <= LEGEND_INSIDE_MAX:
                ax.legend(fontsize=7)
            else:
                ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                          borderaxespad=0.0)
            path = plot_file(out, metric, p.key)
            fig.savefig(path, dpi=DPI, bbox_inches="tight")
            plt.close(fig)
            written.append(path)
    return written
