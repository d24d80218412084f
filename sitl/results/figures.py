"""Figures equivalent to the paper's Figs. 4, 5, 6 and 10, as PNG files."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from medusa_onboard.common.figure_style import (  # noqa: E402
    COLORS,
    DPI,
    NAMES,
    PATHS_ASPECT_RANGE,  # noqa: F401  (re-exported: tests and callers read them here)
    PATHS_AXES_LONG_SIDE,  # noqa: F401
    PATHS_MARGINS,  # noqa: F401
    paths_figsize,
)
from medusa_onboard.common.figure_style import legend_right as _legend_right  # noqa: E402
from sitl.results.depth_figures import write_depth_figures  # noqa: E402
from sitl.results.metrics import true_errors  # noqa: E402

TRIANGLE_EVERY = 100.0
"""Interval between the formation triangles drawn on the map [s]."""


def paths_figure(truth: np.ndarray, title: str) -> plt.Figure:
    """Fig. 4: paths in the horizontal plane (east right, north up, equal scales), start
    points as dots and the formation triangle every :data:`TRIANGLE_EVERY` s; the legend
    sits below the map."""
    east = np.concatenate([truth[f"y{i}"] for i in (1, 2, 3)])
    north = np.concatenate([truth[f"x{i}"] for i in (1, 2, 3)])
    pad = 0.05 * max(np.ptp(east), np.ptp(north), 1.0)
    fig = plt.figure(figsize=paths_figsize(np.ptp(east) + 2 * pad, np.ptp(north) + 2 * pad),
                     layout="constrained")
    ax = fig.add_subplot()
    for i in (2, 3, 1):
        ax.plot(truth[f"y{i}"], truth[f"x{i}"], color=COLORS[i], lw=1.4, label=NAMES[i])
        ax.plot(truth[f"y{i}"][0], truth[f"x{i}"][0], "o", color=COLORS[i])
    step = max(1, int(np.searchsorted(truth["t"], truth["t"][0] + TRIANGLE_EVERY)))
    for row in truth[::step]:
        tri = [(row[f"y{i}"], row[f"x{i}"]) for i in (1, 2, 3, 1)]
        ax.plot(*zip(*tri, strict=True), color="0.3", lw=0.6, ls=":")
    ax.margins(0.05)
    ax.set_aspect("equal", adjustable="datalim")  # fill the box: widen the short side
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(f"{title}: paths")
    ax.grid(alpha=0.3)
    handles = [*ax.get_legend_handles_labels()[0],
               plt.Line2D([], [], marker="o", ls="none", color="0.3", label="start"),
               plt.Line2D([], [], color="0.3", lw=0.6, ls=":",
                          label=f"formation every {TRIANGLE_EVERY:.0f} s")]
    ncol = 5 if fig.get_figwidth() >= 9.0 else 3
    fig.legend(handles=handles, loc="outside lower center", ncol=ncol, fontsize=8)
    return fig


def fig_paths(truth: np.ndarray, out: Path, title: str) -> None:
    """Write :func:`paths_figure` to ``out/fig_paths.png``."""
    fig = paths_figure(truth, title)
    fig.savefig(out / "fig_paths.png", dpi=DPI)
    plt.close(fig)


def fig_errors(truth: np.ndarray, est: np.ndarray, d: float, settle: float, out: Path,
               title: str) -> None:
    """Fig. 5: common and differential mode errors over time (truth and follower's view)."""
    eps, delta = true_errors(truth, d)
    fig, axs = plt.subplots(2, 1, figsize=(10.5, 6), sharex=True, layout="constrained")
    for ax, true, hat, name in (
        (axs[0], eps, est["eps_hat"], "epsilon"),
        (axs[1], delta, est["delta_hat"], "delta"),
    ):
        ax.plot(truth["t"], true, color="k", lw=1.2, label=f"{name}\n(ground truth)")
        ax.plot(est["t"], hat, color="tab:red", lw=0.8, alpha=0.7, label=f"{name}\n(estimated)")
        ax.axvspan(truth["t"][0], settle, color="0.9", label="settling")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(alpha=0.3)
    axs[1].axhline(4, color="tab:green", ls="--", lw=0.8, label="paper's 4 m")
    axs[1].axhline(-4, color="tab:green", ls="--", lw=0.8)
    for ax in axs:
        _legend_right(ax)
    axs[1].set_xlabel("t [s]")
    axs[0].set_title(f"{title}: formation errors")
    fig.savefig(out / "fig_errors.png", dpi=DPI)
    plt.close(fig)


def fig_speed_heading(truth: np.ndarray, est: np.ndarray, headings: list, out: Path,
                      title: str) -> None:
    """Fig. 6: follower speed and headings, with the piggybacked heading samples as dots."""
    fig, axs = plt.subplots(2, 1, figsize=(10.5, 6), sharex=True, layout="constrained")
    axs[0].plot(truth["t"], truth["u1"], color="k", lw=1.0, label="follower surge u")
    axs[0].plot(est["t"], est["v_ref"], color="tab:red", lw=0.8, label="v_ref")
    axs[0].plot(est["t"], est["xi"], color="tab:purple", lw=0.8, label="xi (v_f estimate)")
    axs[0].set_ylabel("speed [m/s]")
    deg = 180.0 / math.pi

    def unwrap(a: np.ndarray) -> np.ndarray:
        return np.unwrap(a) * deg

    # the leaders' headings coincide on lines: leader 3 dashed over leader 2, both over the
    # piggybacked samples, so all three stay visible
    styles = {1: ("-", 1.0, 2), 2: ("-", 1.6, 3), 3: ("--", 1.2, 4)}
    for i in (1, 2, 3):
        ls, lw, z = styles[i]
        axs[1].plot(truth["t"], unwrap(truth[f"psi{i}"]), color=COLORS[i], ls=ls, lw=lw,
                    zorder=z, label=f"psi {NAMES[i]}")
    if headings:
        th = np.array([h[0] for h in headings])
        ph = np.array([h[2] for h in headings])
        ref = np.interp(th, truth["t"], np.unwrap(truth["psi2"]))
        ph = ref + (ph - ref + math.pi) % (2 * math.pi) - math.pi
        axs[1].plot(th, ph * deg, "o", color="tab:green", ms=2.5, alpha=0.5, zorder=1,
                    label="psi_f samples\n(piggyback)")
    axs[1].set_ylabel("heading [deg]")
    axs[1].set_xlabel("t [s]")
    for ax in axs:
        ax.grid(alpha=0.3)
        _legend_right(ax)
    axs[0].set_title(f"{title}: follower speed and headings")
    fig.savefig(out / "fig_speed_heading.png", dpi=DPI)
    plt.close(fig)


def fig_ranges(truth: np.ndarray, est: np.ndarray, ranges: np.ndarray, out: Path,
               title: str) -> None:
    """Fig. 10: true distances vs the filters' continuous estimates and the raw ranges."""
    fig, axs = plt.subplots(2, 1, figsize=(10.5, 6), sharex=True, layout="constrained")
    for ax, i in zip(axs, (2, 3), strict=True):
        z = np.hypot(truth[f"x{i}"] - truth["x1"], truth[f"y{i}"] - truth["y1"])
        ax.plot(truth["t"], z, color="k", lw=1.0, label=f"z{i} (ground truth)")
        ax.plot(est["t"], est[f"z{i}_hat"], color=COLORS[i], lw=0.9, label=f"z{i}_hat (filter)")
        sel = ranges["leader"] == i
        acc = sel & (ranges["accepted"] > 0)
        rej = sel & (ranges["accepted"] == 0)
        ax.plot(ranges["t_mid"][acc], ranges["range"][acc], ".", ms=3, color="tab:green",
                label="acoustic ranges")
        ax.plot(ranges["t_mid"][rej], ranges["range"][rej], "x", ms=4, color="tab:red",
                label="rejected as\noutliers")
        ax.set_ylabel(f"z{i} [m]")
        ax.grid(alpha=0.3)
        _legend_right(ax)
    axs[1].set_xlabel("t [s]")
    axs[0].set_title(f"{title}: distances to the leaders")
    fig.savefig(out / "fig_ranges.png", dpi=DPI)
    plt.close(fig)


def write_figures(res, d: float, settle: float, out: Path, title: str) -> None:
    fig_paths(res.truth, out, title)
    fig_errors(res.truth, res.estimates, d, settle, out, title)
    fig_speed_heading(res.truth, res.estimates, res.headings, out, title)
    fig_ranges(res.truth, res.estimates, res.ranges, out, title)
    write_depth_figures(res, out, title)  # a run under water: depth, slant vs horizontal
