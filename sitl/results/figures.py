"""Figures equivalent to the paper's Figs. 4, 5, 6 and 10, as PNG files."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sitl.results.metrics import true_errors  # noqa: E402

COLORS = {1: "0.55", 2: "tab:blue", 3: "tab:orange"}
NAMES = {1: "follower (1)", 2: "leader 2 (port)", 3: "leader 3 (starboard)"}


def fig_paths(truth: np.ndarray, out: Path, title: str) -> None:
    """Fig. 4: paths in the horizontal plane (east right, north up), triangles every 100 s."""
    fig, ax = plt.subplots(figsize=(7, 6.5))
    for i in (2, 3, 1):
        ax.plot(truth[f"y{i}"], truth[f"x{i}"], color=COLORS[i], lw=1.4, label=NAMES[i])
        ax.plot(truth[f"y{i}"][0], truth[f"x{i}"][0], "o", color=COLORS[i])
    step = max(1, int(np.searchsorted(truth["t"], truth["t"][0] + 100.0)))
    for row in truth[::step]:
        tri = [(row[f"y{i}"], row[f"x{i}"]) for i in (1, 2, 3, 1)]
        ax.plot(*zip(*tri, strict=True), color="0.3", lw=0.6, ls=":")
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(f"{title}: paths (start: filled dots, triangles every 100 s)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig_paths.png", dpi=110)
    plt.close(fig)


def fig_errors(truth: np.ndarray, est: np.ndarray, d: float, settle: float, out: Path,
               title: str) -> None:
    """Fig. 5: common and differential mode errors over time (truth and follower's view)."""
    eps, delta = true_errors(truth, d)
    fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for ax, true, hat, name in (
        (axs[0], eps, est["eps_hat"], "epsilon"),
        (axs[1], delta, est["delta_hat"], "delta"),
    ):
        ax.plot(truth["t"], true, color="k", lw=1.2, label=f"{name} (ground truth)")
        ax.plot(est["t"], hat, color="tab:red", lw=0.8, alpha=0.7, label=f"{name} (estimated)")
        ax.axvspan(truth["t"][0], settle, color="0.9", label="settling")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axs[1].axhline(4, color="tab:green", ls="--", lw=0.8)
    axs[1].axhline(-4, color="tab:green", ls="--", lw=0.8)
    axs[1].set_xlabel("t [s]")
    axs[0].set_title(f"{title}: formation errors (dashed: paper's 4 m)")
    fig.tight_layout()
    fig.savefig(out / "fig_errors.png", dpi=110)
    plt.close(fig)


def fig_speed_heading(truth: np.ndarray, est: np.ndarray, headings: list, out: Path,
                      title: str) -> None:
    """Fig. 6: follower speed and headings, with the piggybacked heading samples as dots."""
    fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    axs[0].plot(truth["t"], truth["u1"], color="k", lw=1.0, label="follower surge u")
    axs[0].plot(est["t"], est["v_ref"], color="tab:red", lw=0.8, label="v_ref")
    axs[0].plot(est["t"], est["xi"], color="tab:purple", lw=0.8, label="xi (v_f estimate)")
    axs[0].set_ylabel("speed [m/s]")
    axs[0].legend(loc="lower right", fontsize=8)
    deg = 180.0 / math.pi

    def unwrap(a: np.ndarray) -> np.ndarray:
        return np.unwrap(a) * deg

    for i in (1, 2, 3):
        axs[1].plot(truth["t"], unwrap(truth[f"psi{i}"]), color=COLORS[i], lw=1.0,
                    label=f"psi {NAMES[i]}")
    if headings:
        th = np.array([h[0] for h in headings])
        ph = np.array([h[2] for h in headings])
        ref = np.interp(th, truth["t"], np.unwrap(truth["psi2"]))
        ph = ref + (ph - ref + math.pi) % (2 * math.pi) - math.pi
        axs[1].plot(th, ph * deg, ".", color="tab:green", ms=3, label="psi_f samples (piggyback)")
    axs[1].set_ylabel("heading [deg]")
    axs[1].set_xlabel("t [s]")
    axs[1].legend(loc="best", fontsize=8)
    for ax in axs:
        ax.grid(alpha=0.3)
    axs[0].set_title(f"{title}: follower speed and headings")
    fig.tight_layout()
    fig.savefig(out / "fig_speed_heading.png", dpi=110)
    plt.close(fig)


def fig_ranges(truth: np.ndarray, est: np.ndarray, ranges: np.ndarray, out: Path,
               title: str) -> None:
    """Fig. 10: true distances vs the filters' continuous estimates and the raw ranges."""
    fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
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
                label="rejected as outliers")
        ax.set_ylabel(f"z{i} [m]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axs[1].set_xlabel("t [s]")
    axs[0].set_title(f"{title}: distances to the leaders")
    fig.tight_layout()
    fig.savefig(out / "fig_ranges.png", dpi=110)
    plt.close(fig)


def write_figures(res, d: float, settle: float, out: Path, title: str) -> None:
    fig_paths(res.truth, out, title)
    fig_errors(res.truth, res.estimates, d, settle, out, title)
    fig_speed_heading(res.truth, res.estimates, res.headings, out, title)
    fig_ranges(res.truth, res.estimates, res.ranges, out, title)
