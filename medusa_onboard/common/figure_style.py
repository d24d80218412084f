"""The look of the project's figures, shared by the simulator's (``sitl/results/figures.py``)
and the ground station's (``medusa-monitor plot``): colours and names per system id, DPI,
the map's page size. No matplotlib import here: the callers have it."""

from __future__ import annotations

COLORS = {1: "0.55", 2: "tab:blue", 3: "tab:orange"}
NAMES = {1: "follower (1)", 2: "leader 2 (port)", 3: "leader 3 (starboard)"}
DPI = 110

PATHS_AXES_LONG_SIDE = 9.0
"""Long side of the map's axes box in fig_paths [in]."""
PATHS_ASPECT_RANGE = (0.45, 1.5)
"""Bounds on the map's axes box height/width: a long narrow track gets a landscape (or
portrait) page with the short side widened, never a thin strip."""
PATHS_MARGINS = (1.0, 1.7)
"""Room around the map's axes box for ticks, labels, title and the legend below [in]."""


def legend_right(ax) -> None:
    """Legend outside the axes (a matplotlib ``Axes``), to the right of it (never over the
    curves)."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)


def paths_figsize(east_span: float, north_span: float) -> tuple[float, float]:
    """Figure size [in] for a map whose data spans ``east_span`` x ``north_span`` [m].

    The axes box takes the data's aspect ratio (height/width) clipped to
    :data:`PATHS_ASPECT_RANGE`, with its long side :data:`PATHS_AXES_LONG_SIDE`; the
    margins for labels and legend are added on top.
    """
    lo, hi = PATHS_ASPECT_RANGE
    aspect = min(hi, max(lo, north_span / max(east_span, 1e-9)))
    long = PATHS_AXES_LONG_SIDE
    w, h = (long, long * aspect) if aspect <= 1.0 else (long / aspect, long)
    return w + PATHS_MARGINS[0], h + PATHS_MARGINS[1]
