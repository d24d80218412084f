"""``medusa-monitor plot FILE.tlog --out DIR``: the paper's figures from a ground station log.

What the shore saw, not ground truth (``medusa-sitl`` draws that from a run's folder):

- ``fig_paths.png`` (paper Fig. 4): the leaders' GNSS tracks, each follower's own
  estimated position (its GLOBAL_POSITION_INT) and its position reconstructed on the
  leaders' fixes (:meth:`~medusa_onboard.monitor.fleet.FleetModel.reconstructed`), east
  right, north up, equal scales, start points as dots;
- ``fig_errors.png`` (Fig. 5): each follower's eps_hat and delta_hat over time, with the
  paper's 4 m;
- ``fig_speed_heading.png`` (Fig. 6): every vehicle's speed over ground and each
  follower's v_ref and xi; every vehicle's heading (unwrapped);
- ``fig_depth.png``, only when the log holds a depth: each vehicle's own (SCALED_PRESSURE)
  and each follower's as each leader relays it (0.25 m steps, at the time of its ping),
  depth down.

Any number of followers (a vehicle's role is its HEARTBEAT's type, not its id): one line
per follower, in its own colour; with one follower the figures are those of before.

Time is the log's receive time, in s since its first record. The messages go through the
same :class:`~medusa_onboard.monitor.fleet.FleetModel` as the dashboard's.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from medusa_onboard.common.figure_style import DPI, legend_right, paths_figsize
from medusa_onboard.links.gcs import relay_names
from medusa_onboard.monitor.fleet import FleetModel
from medusa_onboard.monitor.names import FOLLOWER, text_field
from medusa_onboard.monitor.sources import messages

FIGURES = ("fig_paths.png", "fig_errors.png", "fig_speed_heading.png")
FOLLOWER_SERIES = ("eps_hat", "delta_hat", "v_ref", "xi")
DEPTH_FIGURE = "fig_depth.png"
FOLLOWER_COLORS = ("0.55", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive",
                   "tab:cyan")
LEADER_COLORS = ("tab:blue", "tab:orange")
"""Colours by role, in id order (cycled): the paper's follower grey, leaders blue, orange."""


@dataclass
class LogSeries:
    """Time series [s since the first record] taken from a log through a FleetModel."""

    t0: float
    positions: dict[int, list[tuple[float, float, float]]] = field(
        default_factory=lambda: defaultdict(list))  # sysid -> (t, north, east)
    speeds: dict[int, list[tuple[float, float]]] = field(default_factory=lambda: defaultdict(list))
    headings: dict[int, list[tuple[float, float]]] = field(
        default_factory=lambda: defaultdict(list))  # [rad]
    values: dict[int, dict[str, list[tuple[float, float]]]] = field(
        default_factory=lambda: defaultdict(lambda: defaultdict(list)))  # follower -> series
    reconstructed: dict[int, list[tuple[float, float, float]]] = field(
        default_factory=lambda: defaultdict(list))  # follower -> (t, north, east)
    depths: dict[int, list[tuple[float, float]]] = field(
        default_factory=lambda: defaultdict(list))  # sysid -> (t, own depth [m])
    relayed_depths: dict[tuple[int, int | None], list[tuple[float, float]]] = field(
        default_factory=lambda: defaultdict(list))  # (leader, follower) -> (t of ping, m)
    roles: dict[int, str] = field(default_factory=dict)

    def followers(self) -> list[int]:
        return sorted(i for i, role in self.roles.items() if role == FOLLOWER)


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
        elif kind == "NAMED_VALUE_FLOAT" and v.role != FOLLOWER:
            _relayed_depth(out, model, v.sysid, text_field(m.name))
        elif kind == "NAMED_VALUE_FLOAT":
            name = text_field(m.name)
            if name in FOLLOWER_SERIES:
                out.values[v.sysid][name].append((ts, m.value))
            if name == "q_x":  # once per telemetry burst
                rec = model.reconstructed(v.sysid)
                if rec is not None:
                    out.reconstructed[v.sysid].append((ts, *rec))
    if not out.roles:
        raise ValueError(f"{path}: no vehicle in this log (no HEARTBEAT of a component 1)")
    return out


def _relayed_depth(out: LogSeries, model: FleetModel, leader: int, name: str) -> None:
    """After a leader's relayed ``depth_t`` (the end of a relayed depth): the depth it
    relays of that follower, at its ping's time (one point per new reading)."""
    parsed = relay_names.parse(name)
    if parsed is None or parsed[1] != "depth_t":
        return
    key = parsed[0]
    relays = model.vehicles[leader].relay
    r = relays.by_key.get(key)
    if r is None or r.depth is None or (key is None and relays.keyed):
        return  # the unkeyed copy of a keyed follower is drawn once, under its id
    first = model.follower()
    follower = key if key is not None else (first.sysid if first is not None else None)
    out.relayed_depths[(leader, follower)].append((r.depth.t - out.t0, r.depth.depth))


def _color(s: LogSeries, sysid: int) -> str:
    """The colour of vehicle ``sysid``: by role, in id order (:data:`FOLLOWER_COLORS`)."""
    role = s.roles.get(sysid, FOLLOWER)
    same = sorted(i for i, r in s.roles.items() if r == role)
    palette = FOLLOWER_COLORS if role == FOLLOWER else LEADER_COLORS
    return palette[same.index(sysid) % len(palette)] if sysid in same else palette[0]


def _name(sysid: int | None, role: str) -> str:
    return f"{role} ({sysid})" if role == FOLLOWER else f"{role} {sysid}"


def write_figures(path: Path, out: Path, title: str | None = None) -> list[Path]:
    """Draw :data:`FIGURES` of the log ``path`` into ``out`` (created); returns the files."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    s = series(path)
    one = len(s.followers()) <= 1  # one follower: the figures of before the fleet
    out.mkdir(parents=True, exist_ok=True)
    title = title or Path(path).stem
    written = []

    # ---- paths
    tracks = [*s.positions.values(), *s.reconstructed.values()]
    east = [e for pts in tracks for _, _, e in pts]
    north = [n for pts in tracks for _, n, _ in pts]
    span_e = (max(east) - min(east)) if east else 1.0
    span_n = (max(north) - min(north)) if north else 1.0
    fig = plt.figure(figsize=paths_figsize(span_e * 1.1, span_n * 1.1), layout="constrained")
    ax = fig.add_subplot()
    for sysid in sorted(s.positions, key=lambda i: (s.roles[i] == FOLLOWER, i)):
        pts = np.array(s.positions[sysid])
        follower = s.roles[sysid] == FOLLOWER
        label = _name(sysid, s.roles[sysid]) + (": its estimate" if follower else ": GNSS")
        ax.plot(pts[:, 2], pts[:, 1], color=_color(s, sysid), lw=1.0 if follower else 1.4,
                label=label)
        ax.plot(pts[0, 2], pts[0, 1], "o", color=_color(s, sysid))
    for sysid in sorted(s.reconstructed):
        rec = np.array(s.reconstructed[sysid])
        ax.plot(rec[:, 2], rec[:, 1], color="tab:red" if one else _color(s, sysid), lw=0.9,
                ls="--", label="follower on the leaders' fixes" if one
                else f"{_name(sysid, FOLLOWER)} on the leaders' fixes")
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
        for sysid in sorted(s.values) or [None]:
            pts = np.array(s.values.get(sysid, {}).get(name, [])).reshape(-1, 2)
            ax.plot(pts[:, 0], pts[:, 1], color="tab:red" if one else _color(s, sysid),
                    lw=0.9, label=f"{label}\n(estimated)" if one
                    else f"{label} {_name(sysid, FOLLOWER)}")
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
        axs[0].plot(sp[:, 0], sp[:, 1], color=_color(s, sysid), lw=1.0, label=f"{name} speed")
        hd = np.array(s.headings.get(sysid, [])).reshape(-1, 2)
        if len(hd):
            axs[1].plot(hd[:, 0], np.unwrap(hd[:, 1]) * 180.0 / math.pi, color=_color(s, sysid),
                        lw=1.2, label=f"psi {name}")
    for sysid, values in sorted(s.values.items()):
        for name, color in (("v_ref", "tab:red"), ("xi", "tab:purple")):
            pts = np.array(values.get(name, [])).reshape(-1, 2)
            if len(pts):
                axs[0].plot(pts[:, 0], pts[:, 1], color=color, lw=0.8,
                            ls="-" if one else (":", "-.", "--")[sysid % 3],
                            label=name if one else f"{name} {_name(sysid, FOLLOWER)}")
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
        ax.plot(pts[:, 0], pts[:, 1], color=_color(s, sysid), lw=1.0,
                label=f"{_name(sysid, s.roles[sysid])}: its own")
    one = len(s.followers()) <= 1
    for leader, follower in sorted(s.relayed_depths, key=lambda k: (k[0], k[1] or 0)):
        pts = np.array(s.relayed_depths[(leader, follower)])
        who = "follower" if one else _name(follower, FOLLOWER)
        ax.plot(pts[:, 0], pts[:, 1], "." if one else "x", ms=3, color=_color(s, leader),
                label=f"{who} relayed by {_name(leader, s.roles[leader])}")
    ax.invert_yaxis()
    ax.set_ylabel("depth [m]")
    ax.set_xlabel("t [s since the log's start]")
    ax.grid(alpha=0.3)
    legend_right(ax)
    ax.set_title(f"{title}: depth")
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path
