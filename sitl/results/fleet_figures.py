"""A fleet's figures (issue 19): every follower's track on the map and its slot errors,
one line per follower (:func:`write_fleet_figures`). The speed, heading, range and depth
figures of a one-follower run are drawn for the fleet's first follower, on its
:func:`~sitl.results.fleet.paper_result` (whatever the vehicles' ids)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from medusa_onboard.common.figure_style import DPI, paths_figsize  # noqa: E402
from medusa_onboard.common.figure_style import legend_right as _legend_right  # noqa: E402
from sitl.results.fleet import (  # noqa: E402
    FOLLOWER_COLUMN,
    paper_result,
    paper_view,
    rows_of,
)
from sitl.results.metrics import true_errors  # noqa: E402

FOLLOWER_COLORS = ("0.45", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive",
                   "tab:cyan", "tab:red")
"""One colour per follower, in the fleet's order (cycled); the leaders keep theirs."""
LEADER_COLORS = ("tab:blue", "tab:orange")


def _color(n: int) -> str:
    return FOLLOWER_COLORS[n % len(FOLLOWER_COLORS)]


def fleet_paths_figure(truth: np.ndarray, followers: tuple[int, ...],
                       leaders: tuple[int, int], title: str) -> plt.Figure:
    """Every vehicle's path (east right, north up, equal scales), its start as a dot."""
    ids = (*followers, *leaders)
    east = np.concatenate([truth[f"y{i}"] for i in ids])
    north = np.concatenate([truth[f"x{i}"] for i in ids])
    pad = 0.05 * max(np.ptp(east), np.ptp(north), 1.0)
    fig = plt.figure(figsize=paths_figsize(np.ptp(east) + 2 * pad, np.ptp(north) + 2 * pad),
                     layout="constrained")
    ax = fig.add_subplot()
    lines = [(i, LEADER_COLORS[k], f"leader {i} ({('port', 'starboard')[k]})")
             for k, i in enumerate(leaders)]
    lines += [(i, _color(n), f"follower {i}") for n, i in enumerate(followers)]
    for i, color, name in lines:
        ax.plot(truth[f"y{i}"], truth[f"x{i}"], color=color, lw=1.2, label=name)
        ax.plot(truth[f"y{i}"][0], truth[f"x{i}"][0], "o", color=color)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(f"{title}: paths of the fleet")
    ax.grid(alpha=0.3)
    fig.legend(loc="outside lower center", ncol=min(4, len(lines)), fontsize=8)
    return fig


def fleet_errors_figure(truth: np.ndarray, slots: dict[int, tuple[float, float] | None],
                        leaders: tuple[int, int], d: float, settle: float,
                        title: str) -> plt.Figure:
    """eps and delta from ground truth, each follower against its own slot (``slots``:
    its desired ranges, None the paper's (d, d)), one line per follower."""
    fig, axs = plt.subplots(2, 1, figsize=(10.5, 6), sharex=True, layout="constrained")
    for n, (i, slot) in enumerate(slots.items()):
        eps, delta = true_errors(paper_view(truth, i, leaders), d, slot)
        for ax, e in zip(axs, (eps, delta), strict=True):
            ax.plot(truth["t"], e, color=_color(n), lw=1.0, label=f"follower {i}")
    for ax, name in zip(axs, ("epsilon", "delta"), strict=True):
        ax.axvspan(truth["t"][0], settle, color="0.9", label="settling")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(alpha=0.3)
        _legend_right(ax)
    axs[1].set_xlabel("t [s]")
    axs[0].set_title(f"{title}: formation errors, each follower to its slot (ground truth)")
    return fig


def write_fleet_figures(res, slots: dict[int, tuple[float, float] | None],
                        leaders: tuple[int, int], d: float, settle: float, out: Path,
                        title: str) -> None:
    """``fig_paths.png`` and ``fig_errors.png`` of the fleet; the one-follower figures of
    speed, headings, ranges and depth for its first follower."""
    from sitl.results.depth_figures import write_depth_figures
    from sitl.results.figures import fig_ranges, fig_speed_heading

    followers = tuple(slots)
    for name, fig in (("fig_paths.png", fleet_paths_figure(res.truth, followers, leaders, title)),
                      ("fig_errors.png", fleet_errors_figure(res.truth, slots, leaders, d,
                                                             settle, title))):
        fig.savefig(out / name, dpi=DPI)
        plt.close(fig)
    first = followers[0]
    view = paper_result(res, first, leaders, rows_of(res.estimates, first),
                        rows_of(res.ranges, first))
    sub = f"{title} (follower {first})"
    fig_speed_heading(view.truth, view.estimates, view.headings, out, sub)
    fig_ranges(view.truth, view.estimates, view.ranges, out, sub)
    write_depth_figures(view, out, sub)


def is_fleet(res) -> bool:
    """True for a fleet's tables (their follower column)."""
    return FOLLOWER_COLUMN in (res.estimates.dtype.names or ())
