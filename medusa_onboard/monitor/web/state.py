"""The fleet as the browser ground station's JSON (no I/O): one snapshot per update.

:func:`snapshot` turns a :class:`~medusa_onboard.monitor.fleet.FleetModel` (and the
:class:`~medusa_onboard.monitor.web.tracks.Tracks` kept beside it) into a dict of plain
numbers and strings, at the time ``now`` [s, the source's clock]:

- ``vehicles``: per vehicle its role, mode, armed, position (x north, y east of the mission
  origin [m]; lat/lon [deg]), heading [rad, NED], speed [m/s], depth [m], link health
  (messages/s over the model's rate window, the acoustic drop rate [0..1], seconds since
  last heard, stale or not, the telemetry gate's trust mark);
- ``formations``: per follower eps, delta [m], the range success rate, pos_sd [m] (the
  1-sigma of its estimate along its worst axis), ``ellipse`` (its 1-sigma ellipse in the
  local frame from the covariance the follower sends, rotated by psi_f_hat as the
  reconstructed position: semi-axes ``a`` >= ``b`` [m], ``angle`` of ``a`` [rad, NED,
  clockwise from north]; None without a covariance, e.g. an old .tlog: the page draws a
  circle of pos_sd), its estimate (the follower's own GLOBAL_POSITION_INT), its position
  reconstructed on the leaders' fixes, its slot, the estimated ranges of the last cycle
  (``ranges``: ``z2_hat``, ``z3_hat`` from the first and the second leader by system id to
  the estimate) and the measured ones (``measured``: the last range measured to each
  leader, ``zm_<id>``, drawn from the leader towards the estimate with that length, with
  its ``age`` and ``max_age`` [s] = :data:`MEASURED_PERIODS` range periods as flown (else
  :data:`MEASURED_MAX_AGE`); an older one is left out);
- ``alerts``, ``log`` (the entries newer than the page's cursor), ``tracks`` (the points
  newer than the page's cursors), ``origin`` (the frame's lat0, lon0 and metres per degree,
  for the grid's lat/lon labels).

Slots: from the mission's plan when given (``slots``: follower id -> (x, y) in the formation
frame), else the paper's triangle on the baseline the two leaders report (``x = -sqrt(3)/2
d``, d their distance); placed on the leaders' midpoint along the follower's psi_f_hat (its
formation heading), else the leaders' mean heading.
"""

from __future__ import annotations

import math
from typing import Any

from medusa_onboard.monitor.fleet import FleetModel, LogEntry, VehicleState
from medusa_onboard.monitor.frame import covariance_to_ned, ellipse_axes, to_ned
from medusa_onboard.monitor.measured import MeasuredRange
from medusa_onboard.monitor.web.tracks import Tracks

MEASURED_PERIODS = 2.0
"""A measured range is shown for this many range periods after it was measured."""
MEASURED_MAX_AGE = 20.0
"""[s] how long one is shown before its period is known (two ranges of that leader)."""
SIGMA = 1.0
"""The ellipse drawn: this many sigma (the page's legend says so)."""

SlotTable = dict[int, tuple[float, float]]
"""Follower id -> its slot (x behind < 0, y starboard) [m] in the formation frame."""


def _num(v: float | None, nd: int = 3) -> float | None:
    """A finite number rounded to ``nd`` decimals, else None (JSON has no NaN)."""
    if v is None or not math.isfinite(v):
        return None
    return round(float(v), nd)


def _xy(p: tuple[float, float] | None) -> list[float] | None:
    if p is None or not all(math.isfinite(c) for c in p):
        return None
    return [round(p[0], 2), round(p[1], 2)]


def vehicle_json(model: FleetModel, v: VehicleState, now: float) -> dict[str, Any]:
    th = model.thresholds
    depth = model.depth_of(v)
    silent = now - v.last_heard
    return {
        "sysid": v.sysid, "role": v.role, "mode": v.mode, "armed": v.armed,
        "x": _num(v.x, 2), "y": _num(v.y, 2), "lat": _num(v.lat, 7), "lon": _num(v.lon, 7),
        "heading": _num(v.heading), "speed": _num(v.speed),
        "depth": _num(depth.depth if depth is not None else None, 2),
        "rate": _num(v.rate(now, th.rate_window), 1), "drop_rate": _num(v.drop_rate),
        "silent": _num(silent, 1), "stale": silent > th.stale_after, "trust": v.trust,
    }


def _midpoint_heading(model: FleetModel, psi: float | None
                      ) -> tuple[tuple[float, float], float, float] | None:
    """(the two leaders' midpoint [m], the formation heading [rad], their distance [m]);
    None without two leader fixes or a heading."""
    lds = [ld for ld in model.leaders() if ld.x is not None and ld.y is not None]
    if len(lds) < 2:
        return None
    a, b = lds[0], lds[1]
    mid = (0.5 * (a.x + b.x), 0.5 * (a.y + b.y))  # type: ignore[operator]
    if psi is None or not math.isfinite(psi):
        hs = [ld.heading for ld in (a, b) if ld.heading is not None]
        if not hs:
            return None
        psi = math.atan2(sum(math.sin(h) for h in hs), sum(math.cos(h) for h in hs))
    return mid, psi, math.hypot(a.x - b.x, a.y - b.y)  # type: ignore[operator]


def slot_ned(model: FleetModel, follower: int, slots: SlotTable | None
             ) -> tuple[float, float] | None:
    """Where ``follower``'s slot is now [m, local NED] (see the module docstring)."""
    f = model.vehicles.get(follower)
    placed = _midpoint_heading(model, f.values.get("psi_f_hat") if f is not None else None)
    if placed is None:
        return None
    mid, psi, d = placed
    q = slots.get(follower) if slots else None
    if q is None:
        q = (-math.sqrt(3.0) / 2.0 * d, 0.0)
    return to_ned(mid, psi, q)


def formation_json(model: FleetModel, follower: int, slots: SlotTable | None
                   ) -> dict[str, Any]:
    fm = model.formation(follower)
    f = model.vehicles.get(follower)
    est = (f.x, f.y) if f is not None and f.x is not None and f.y is not None else None
    ranges = []
    vals = f.values if f is not None else {}
    for ld, name in zip(model.leaders(), ("z2_hat", "z3_hat"), strict=False):
        r = vals.get(name)
        if ld.x is not None and ld.y is not None and r is not None and est is not None:
            ranges.append({"leader": ld.sysid, "range": _num(r, 2),
                           "from": _xy((ld.x, ld.y)), "to": _xy(est)})
    return {
        "follower": follower, "eps": _num(fm.eps), "delta": _num(fm.delta),
        "ellipse": ellipse_json(fm.pos_cov, vals.get("psi_f_hat")),
        "measured": measured_json(model, fm.measured, est),
        "range_success": _num(fm.range_success), "pos_sd": _num(fm.pos_sd),
        "relayed_mode": fm.relayed_mode, "estimate": _xy(est),
        "reconstructed": _xy(fm.reconstructed), "slot": _xy(slot_ned(model, follower, slots)),
        "ranges": ranges,
    }


def ellipse_json(cov: tuple[float, float, float] | None, psi: float | None
                 ) -> dict[str, float] | None:
    """The :data:`SIGMA` ellipse of a formation-frame covariance in the local frame (see
    the module docstring); None without a covariance or a formation heading."""
    if cov is None or psi is None or not math.isfinite(psi):
        return None
    axes = ellipse_axes(covariance_to_ned(psi, cov), SIGMA)
    if axes is None:
        return None
    return {"a": round(axes[0], 3), "b": round(axes[1], 3), "angle": round(axes[2], 4),
            "sigma": SIGMA}


def measured_json(model: FleetModel, measured: tuple[MeasuredRange, ...],
                  est: tuple[float, float] | None) -> list[dict[str, Any]]:
    """The measured ranges still shown (see the module docstring): from the leader's fix
    towards ``est`` [m, local NED], ``range`` long."""
    out = []
    for m in measured:
        ld = model.vehicles.get(m.leader)
        if ld is None or ld.x is None or ld.y is None or est is None or m.age is None:
            continue
        max_age = MEASURED_PERIODS * m.period if m.period else MEASURED_MAX_AGE
        dx, dy = est[0] - ld.x, est[1] - ld.y
        n = math.hypot(dx, dy)
        if m.age > max_age or n == 0.0:
            continue
        to = (ld.x + dx / n * m.range, ld.y + dy / n * m.range)
        out.append({"leader": m.leader, "range": _num(m.range, 2), "age": _num(m.age, 1),
                    "max_age": _num(max_age, 1), "from": _xy((ld.x, ld.y)), "to": _xy(to)})
    return out


def log_json(e: LogEntry) -> dict[str, Any]:
    return {"t": round(e.t, 3), "sysid": e.sysid, "kind": e.kind, "severity": e.severity,
            "text": e.text}


def new_log(model: FleetModel, cursor: int) -> list[dict[str, Any]]:
    """The log entries appended since ``cursor`` (a count of :attr:`FleetModel.log_count`),
    at most those the model still holds."""
    new = min(model.log_count - cursor, len(model.log))
    return [log_json(e) for e in list(model.log)[-new:]] if new > 0 else []


def origin_json(model: FleetModel) -> dict[str, float]:
    fr = model.frame
    return {"lat0": fr.lat0, "lon0": fr.lon0, "m_per_deg_lat": fr.m_per_deg_lat,
            "m_per_deg_lon": fr.m_per_deg_lon}


def snapshot(model: FleetModel, tracks: Tracks, now: float, *, cursors: dict[int, int],
             log_cursor: int, slots: SlotTable | None = None) -> dict[str, Any]:
    """The fleet at ``now`` for one page whose copy has the tracks up to ``cursors`` and
    the log up to ``log_cursor`` (see the module docstring; ``cursors`` is moved on)."""
    return {
        "type": "state",
        "t": _num(now, 3),
        "vehicles": [vehicle_json(model, model.vehicles[i], now) for i in sorted(model.vehicles)],
        "formations": [formation_json(model, i, slots) for i in model.follower_ids()],
        "alerts": [{"sysid": a.sysid, "kind": a.kind, "text": a.text}
                   for a in model.alerts(now)],
        "log": new_log(model, log_cursor),
        "log_count": model.log_count,
        "tracks": {str(k): v for k, v in tracks.since(cursors).items()},
        "origin": origin_json(model),
    }
