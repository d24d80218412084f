"""Figures of a run under water, beside the paper's four: the follower's depth against time
(truth, its plan's reference) and each leader's slant range against the horizontal
distance the formation is defined in. Written only for a run whose follower dived."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from medusa_onboard.common.figure_style import COLORS, DPI  # noqa: E402
from medusa_onboard.common.figure_style import legend_right as _legend_right  # noqa: E402
from sitl.results.depth_scores import dived  # noqa: E402


def fig_depth(truth: np.ndarray, est: np.ndarray, out: Path, title: str) -> None:
    """Depth [m, down] against time: the follower's true depth and its plan's reference."""
    fig, ax = plt.subplots(figsize=(10.5, 3.6), layout="constrained")
    ax.plot(truth["t"], truth["z1"], color=COLORS[1], lw=1.2, label="depth (ground truth)")
    if "depth_ref" in (est.dtype.names or ()):
        ax.plot(est["t"], est["depth_ref"], color="k", lw=0.8, ls="--", label="reference")
    ax.invert_yaxis()
    ax.set_xlabel("t [s]")
    ax.set_ylabel("depth [m]")
    ax.set_title(f"{title}: follower depth")
    ax.grid(alpha=0.3)
    _legend_right(ax)
    fig.savefig(out / "fig_depth.png", dpi=DPI)
    plt.close(fig)


def fig_slant(truth: np.ndarray, ranges: np.ndarray, out: Path, title: str) -> None:
    """Per leader: the true slant range (transducer to transducer), the true horizontal
    distance, and the measured (slant) ranges: the gap is what the projection removes."""
    fig, axs = plt.subplots(2, 1, figsize=(10.5, 6), sharex=True, layout="constrained")
    for ax, i in zip(axs, (2, 3), strict=True):
        h = np.hypot(truth[f"x{i}"] - truth["x1"], truth[f"y{i}"] - truth["y1"])
        sel = ranges["leader"] == i
        ax.plot(truth["t"], h, color="k", lw=1.0, label=f"horizontal z{i} (truth)")
        if "true_range" in (ranges.dtype.names or ()):
            order = np.argsort(ranges["t_mid"][sel])
            ax.plot(ranges["t_mid"][sel][order], ranges["true_range"][sel][order],
                    color=COLORS[i], lw=0.9, label=f"slant z{i} (truth)")
        ax.plot(ranges["t_mid"][sel], ranges["range"][sel], ".", ms=3, color="tab:green",
                label="acoustic ranges (slant)")
        ax.set_ylabel(f"z{i} [m]")
        ax.grid(alpha=0.3)
        _legend_right(ax)
    axs[1].set_xlabel("t [s]")
    axs[0].set_title(f"{title}: slant and horizontal ranges")
    fig.savefig(out / "fig_slant.png", dpi=DPI)
    plt.close(fig)


def write_depth_figures(res, out: Path, title: str) -> list[str]:
    """Both figures when the follower dived; the names written."""
    if not dived(res.truth):
        return []
    fig_depth(res.truth, res.estimates, out, title)
    fig_slant(res.truth, res.ranges, out, title)
    return ["fig_depth.png", "fig_slant.png"]
