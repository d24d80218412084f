"""``medusa-monitor plot FILE.tlog --out DIR``: the paper's figures from a ground station log.

What the shore saw, not ground truth (``medusa-sitl`` draws that from a run's folder):

- ``fig_paths.png`` (paper Fig. 4): the leaders' GNSS tracks, the follower's own estimated
  position (its GLOBAL_POSITION_INT) and its position reconstructed on the leaders' fixes
  (:meth:`~medusa_onboard.monitor.fleet.FleetModel.reconstructed`), east right, north up,
  equal scales, start points as dots;
- ``fig_errors.png`` (Fig. 5): the follower's eps_hat and delta_hat over time, with the
  paper's 4 m;
- ``fig_speed_heading.png`` (Fig. 6): every vehicle's speed over ground and the follower's
  v_ref and xi; every vehicle's heading (unwrapped);
- ``fig_depth.png``, only when the log holds a depth: each vehicle's own (SCALED_PRESSURE)
  and the follower's as the leaders relay it (0.25 m steps, at the time of its ping),
  depth down.

Time is the log's receive time, in s since its first record. The messages go through the
same :class:`~medusa_onboard.monitor.fleet.FleetModel` as the dashboard's.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from medusa_onboard.common.figure_style import COLORS, DPI, NAMES, legend_right, paths_figsize
from medusa_onboard.monitor.fleet import FOLLOWER, FleetModel, text_field
from medusa_onboard.monitor.sources import messages

FIGURES = ("fig_paths.png", "fig_errors.png", "fig_speed_heading.png")
FOLLOWER_SERIES = ("eps_hat", "delta_hat", "v_ref", "xi")
DEPTH_FIGURE = "fig_depth.png"


@dataclass
class LogSeries:
    """Time series [s since the first record] taken from a log through a FleetModel."""

    t0: float
    positions: dict[int, list[tuple[float, float, float]]] = field(
        default_factory=lambda: defaultdict(list))  # sysid -> (t, north, east)
    speeds: dict[int, list[tuple[float, float]]] = field(default_factory=lambda: defaultdict(list))
    headings: dict[int, list[tuple[float, float]]] = field(
        default_factory=lambda: defaultdict(list))  # [rad]
    values: dict[str, list[tuple[float, float]]] = field(
        default_factory=lambda: defaultdict(list))  # follower NAMED_VALUE_FLOATs
    reconstructed: list[tuple[float, float, float]] = field(default_factory=list)
    depths: dict[int, list[tuple[float, float]]] = field(
        default_factory=lambda: defaultdict(list))  # sysid -> (t, own depth [m])
    relayed_depths: dict[int, list[tuple[float, float]]] = field(
        default_factory=lambda: defaultdict(list))  # leader -> (t of the ping, depth [m])
    roles: dict[int, str] = field(default_factory=dict)


def series(path: Path) -> LogSeries:
    """Every position, speed, heading and follower value of the log at ``path``. Raises
    ValueError when it holds no message of a vehicle."""
    msgs = messages(path)
    if not msgs:
        raise ValueError(f"{path}: no MAVLink frame in this file")
    model = FleetModel()
    out = LogSeries(t0=msgs[0][0])
    for t, m in msgs:
        v = model.update(m, t)
        if v is None:
            continue
        ts = t - out.t0
        out.roles[v.sysid] = v.role
        kind = m.get_type()
        if kind == "GLOBAL_POSITION_INT" and v.x is not None:
            out.positions[v.sysid].append((ts, v.x, v.y))
            if v.speed is not None:
                out.speeds[v.sysid].append((ts, v.speed))
        elif kind == "VFR_HUD":
            out.speeds[v.sysid].append((ts, v.speed))
        elif kind == "ATTITUDE":
            out.headings[v.sysid].append((ts, v.heading))
        elif kind == "SCALED_PRESSURE" and v.depth is not None:
            out.depths[v.sysid].append((ts, v.depth.depth))
        elif (kind == "NAMED_VALUE_FLOAT" and text_field(m.name) == "f_depth_t"
              and v.relayed_depth is not None):
            out.relayed_depths[v.sysid].append((v.relayed_depth.t - out.t0,
                                                v.relayed_depth.depth))
        elif kind == "NAMED_VALUE_FLOAT" and v.role == FOLLOWER:
            name = text_field(m.name)
            if name in FOLLOWER_SERIES:
                out.values[name].append((ts, m.value))
            if name == "q_x":  # once per telemetry burst
                rec = model.reconstructed()
                if rec is not None:
                    out.reconstructed.append((ts, *rec))
    if not out.roles:
        raise ValueError(f"{path}: no vehicle in this log (no HEARTBEAT of a component 1)")
    return out


def _color(sysid: int) -> str:
    return COLORS.get(sysid, "tab:green")


def _name(sysid: int, role: str) -> str:
    return NAMES.get(sysid, f"{role} ({sysid})")


def write_figures(path: Path, out: Path, title: str | None = None) -> list[Path]:
    """Draw :data:`FIGURES` of the log ``path`` into ``out`` (created); returns the files."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    s = series(path)
    out.mkdir(parents=True, exist_ok=True)
    title = title or Path(path).stem
    written = []

    # ---- paths
    east = [e for pts in s.positions.values() for _, _, e in pts] + [e for *_, e in
                                                                      s.reconstructed]
    north = [n for pts in s.positions.values() for _, n, _ in pts] + [n for _, n, _ in
                                                                       s.reconstructed]
    span_e = (max(east) - min(east)) if east else 1.0
    span_n = (max(north) - min(north)) if north else 1.0
    fig = plt.figure(figsize=paths_figsize(span_e * 1.1, span_n * 1.1), layout="constrained")
    ax = fig.add_subplot()
    for sysid in sorted(s.positions, key=lambda i: (s.roles[i] == FOLLOWER, i)):
        pts = np.array(s.positions[sysid])
        follower = s.roles[sysid] == FOLLOWER
        label = _name(sysid, s.roles[sysid]) + (": its estimate" if follower else ": GNSS")
        ax.plot(pts[:, 2], pts[:, 1], color=_color(sysid), lw=1.0 if follower else 1.4,
                label=label)
        ax.plot(pts[0, 2], pts[0, 1], "o", color=_color(sysid))
    if s.reconstructed:
        rec = np.array(s.reconstructed)
        ax.plot(rec[:, 2], rec[:, 1], color="tab:red", lw=0.9, ls="--",
                label="follower on the leaders' fixes")
    ax.margins(0.05)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(f"{title}: paths (ground station log)")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        fig.legend(loc="outside lower center", ncol=2, fontsize=8)
    written.append(out / FIGURES[0])
    fig.savefig(written[-1], dpi=DPI)
    plt.close(fig)

    # ---- errors
    fig, axs = plt.subplots(2, 1, figsize=(10.5, 6), sharex=True, layout="constrained")
    for ax, name, label in ((axs[0], "eps_hat", "epsilon"), (axs[1], "delta_hat", "delta")):
        pts = np.array(s.values.get(name, [])).reshape(-1, 2)
        ax.plot(pts[:, 0], pts[:, 1], color="tab:red", lw=0.9, label=f"{label}\n(estimated)")
        ax.set_ylabel(f"{label} [m]")
        ax.grid(alpha=0.3)
    axs[1].axhline(4, color="tab:green", ls="--", lw=0.8, label="paper's 4 m")
    axs[1].axhline(-4, color="tab:green", ls="--", lw=0.8)
    for ax in axs:
        legend_right(ax)
    axs[1].set_xlabel("t [s since the log's start]")
    axs[0].set_title(f"{title}: formation errors (follower's estimates)")
    written.append(out / FIGURES[1])
    fig.savefig(written[-1], dpi=DPI)
    plt.close(fig)

    # ---- speeds and headings
    fig, axs = plt.subplots(2, 1, figsize=(10.5, 6), sharex=True, layout="constrained")
    for sysid in sorted(s.roles):
        name = _name(sysid, s.roles[sysid])
        sp = np.array(s.speeds.get(sysid, [])).reshape(-1, 2)
        axs[0].plot(sp[:, 0], sp[:, 1], color=_color(sysid), lw=1.0, label=f"{name} speed")
        hd = np.array(s.headings.get(sysid, [])).reshape(-1, 2)
        if len(hd):
            axs[1].plot(hd[:, 0], np.unwrap(hd[:, 1]) * 180.0 / math.pi, color=_color(sysid),
                        lw=1.2, label=f"psi {name}")
    for name, color in (("v_ref", "tab:red"), ("xi", "tab:purple")):
        pts = np.array(s.values.get(name, [])).reshape(-1, 2)
        if len(pts):
            axs[0].plot(pts[:, 0], pts[:, 1], color=color, lw=0.8, label=name)
    axs[0].set_ylabel("speed [m/s]")
    axs[1].set_ylabel("heading [deg]")
    axs[1].set_xlabel("t [s since the log's start]")
    for ax in axs:
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            legend_right(ax)
    axs[0].set_title(f"{title}: speeds and headings")
    written.append(out / FIGURES[2])
    fig.savefig(written[-1], dpi=DPI)
    plt.close(fig)
    if s.depths or s.relayed_depths:
        written.append(_depth_figure(s, out / DEPTH_FIGURE, title))
    return written


def _depth_figure(s: LogSeries, path: Path, title: str) -> Path:
    """The depths of ``s`` over time, depth growing downwards, saved at ``path``."""
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(10.5, 3.5), layout="constrained")
    for sysid in sorted(s.depths):
        pts = np.array(s.depths[sysid])
        ax.plot(pts[:, 0], pts[:, 1], color=_color(sysid), lw=1.0,
                label=f"{_name(sysid, s.roles[sysid])}: its own")
    for leader in sorted(s.relayed_depths):
        pts = np.array(s.relayed_depths[leader])
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=3, color=_color(leader),
                label=f"follower relayed by {_name(leader, s.roles[leader])}")
    ax.invert_yaxis()
    ax.set_ylabel("depth [m]")
    ax.set_xlabel("t [s since the log's start]")
    ax.grid(alpha=0.3)
    legend_right(ax)
    ax.set_title(f"{title}: depth")
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path
