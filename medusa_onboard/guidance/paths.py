"""Planar paths made of line and arc segments, in the local NED frame.

Frame and units: local NED metres, ``x`` = north, ``y`` = east; headings in radians, 0 = north,
positive clockwise seen from above. Arc length ``s`` in metres from the start of the path.

Sign conventions used throughout the package:

- *lateral* / cross-track: positive = to **starboard** (right) of the direction of travel;
- *curvature*: positive = the path turns **clockwise** (to starboard), ``kappa = +1/R``;
- an :class:`Arc`'s ``start_angle`` is the polar angle of its start point about the centre,
  measured like a heading (0 = the point is north of the centre, pi/2 = east of it), so the
  point at polar angle ``a`` is ``(cx + R cos a, cy + R sin a)``; ``sweep`` is signed,
  positive = clockwise travel (the centre is then to starboard).

A :class:`Path` made by :meth:`Path.offset` is the parallel curve at a fixed lateral offset.
Its segments correspond one to one with the base path's, lines keep their length and arcs
change radius to ``R' = R (1 - kappa l)`` for an offset ``l``, so an offset path's arc length
differs from the base path's on arcs. The offset path remembers its base and converts arc
lengths explicitly with :meth:`Path.to_base` / :meth:`Path.from_base` (same segment, same
fraction of it, i.e. the same normal line).
"""

from __future__ import annotations

import math
import warnings
from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated, Literal

from pydantic import Field, model_validator

from medusa_onboard.common.angles import TWO_PI, wrap_pi
from medusa_onboard.common.config import Model

Point = tuple[float, float]

CONTINUITY_TOL = 1e-6
"""Largest gap [m] allowed between the end of a segment and the start of the next."""

TANGENT_TOL = 1e-6
"""Largest heading jump [rad] at a joint before the path counts as not smooth (G1)."""

MIN_SEGMENT_LENGTH = CONTINUITY_TOL
"""Shortest segment [m]: a shorter one is degenerate (no direction for a line, no turn for
an arc) and is refused when built."""


def _check_finite(what: str, **values: float) -> None:
    """Raise ValueError naming the first of ``values`` that is NaN or infinite."""
    for name, v in values.items():
        if not math.isfinite(v):
            raise ValueError(f"{what} {name} must be finite, got {v}")


@dataclass(frozen=True)
class Line:
    """Straight segment from ``start`` to ``end`` (NED metres)."""

    start: Point
    end: Point
    length: float = field(init=False, repr=False, compare=False)
    _c: float = field(init=False, repr=False, compare=False)  # cos(heading)
    _s: float = field(init=False, repr=False, compare=False)  # sin(heading)
    _h: float = field(init=False, repr=False, compare=False)  # heading [rad]

    def __post_init__(self) -> None:
        _check_finite("line", start_north=self.start[0], start_east=self.start[1],
                      end_north=self.end[0], end_east=self.end[1])
        dx = self.end[0] - self.start[0]
        dy = self.end[1] - self.start[1]
        n = math.hypot(dx, dy)
        if not n >= MIN_SEGMENT_LENGTH:
            raise ValueError(
                f"line of zero length: start {self.start} and end {self.end} are less than "
                f"{MIN_SEGMENT_LENGTH} m apart"
            )
        object.__setattr__(self, "length", n)
        object.__setattr__(self, "_c", dx / n)
        object.__setattr__(self, "_s", dy / n)
        object.__setattr__(self, "_h", math.atan2(dy, dx))

    @property
    def start_point(self) -> Point:
        return self.start

    @property
    def end_point(self) -> Point:
        return self.end

    @property
    def curvature(self) -> float:
        """Signed curvature [1/m]: 0 for a line."""
        return 0.0

    def point_at(self, sa: float) -> Point:
        """Point at arc length ``sa`` [m] from the segment start (not clamped)."""
        return (self.start[0] + sa * self._c, self.start[1] + sa * self._s)

    def heading_at(self, sa: float) -> float:
        """Tangent heading [rad]."""
        return self._h

    def closest(self, x: float, y: float, lo: float, hi: float) -> tuple[float, float]:
        """Arc length in ``[lo, hi]`` of the point nearest to ``(x, y)``, and its squared
        distance."""
        sa = (x - self.start[0]) * self._c + (y - self.start[1]) * self._s
        sa = lo if sa < lo else hi if sa > hi else sa
        dx = x - self.start[0] - sa * self._c
        dy = y - self.start[1] - sa * self._s
        return sa, dx * dx + dy * dy

    def offset(self, lateral: float) -> Line:
        """Parallel line shifted ``lateral`` metres to starboard (+) or port (-)."""
        nx, ny = -self._s * lateral, self._c * lateral  # starboard normal = heading + pi/2
        return Line((self.start[0] + nx, self.start[1] + ny), (self.end[0] + nx, self.end[1] + ny))


@dataclass(frozen=True)
class Arc:
    """Circular arc: ``center`` (NED m), ``radius`` [m] > 0, ``start_angle`` [rad] (polar angle
    of the start point about the centre, measured as a heading), ``sweep`` [rad], signed,
    positive = clockwise (turning to starboard), ``0 < |sweep| <= 2 pi``."""

    center: Point
    radius: float
    start_angle: float
    sweep: float
    length: float = field(init=False, repr=False, compare=False)
    _dir: float = field(init=False, repr=False, compare=False)  # +1 clockwise, -1 anticlockwise

    def __post_init__(self) -> None:
        _check_finite("arc", center_north=self.center[0], center_east=self.center[1],
                      radius=self.radius, start_angle=self.start_angle, sweep=self.sweep)
        if not self.radius > 0.0:
            raise ValueError(f"arc radius must be > 0, got {self.radius}")
        if not 0.0 < abs(self.sweep) <= TWO_PI + 1e-12:
            raise ValueError(f"arc sweep must satisfy 0 < |sweep| <= 2 pi, got {self.sweep}")
        if not self.radius * abs(self.sweep) >= MIN_SEGMENT_LENGTH:
            raise ValueError(
                f"arc of zero length: radius {self.radius} m x |sweep| {abs(self.sweep)} rad "
                f"< {MIN_SEGMENT_LENGTH} m"
            )
        object.__setattr__(self, "length", self.radius * abs(self.sweep))
        object.__setattr__(self, "_dir", 1.0 if self.sweep > 0.0 else -1.0)

    @property
    def start_point(self) -> Point:
        return self.point_at(0.0)

    @property
    def end_point(self) -> Point:
        return self.point_at(self.length)

    @property
    def curvature(self) -> float:
        """Signed curvature [1/m]: ``+1/R`` clockwise, ``-1/R`` anticlockwise."""
        return self._dir / self.radius

    def point_at(self, sa: float) -> Point:
        a = self.start_angle + self._dir * sa / self.radius
        return (
            self.center[0] + self.radius * math.cos(a),
            self.center[1] + self.radius * math.sin(a),
        )

    def heading_at(self, sa: float) -> float:
        return wrap_pi(self.start_angle + self._dir * (sa / self.radius + 0.5 * math.pi))

    def closest(self, x: float, y: float, lo: float, hi: float) -> tuple[float, float]:
        """Arc length in ``[lo, hi]`` of the point nearest to ``(x, y)``, and its squared
        distance."""
        r = self.radius
        dx = x - self.center[0]
        dy = y - self.center[1]
        rho = math.hypot(dx, dy)
        phi = math.atan2(dy, dx)
        # angle travelled from the start to the polar angle of p, in [0, 2 pi)
        d = (self._dir * (phi - self.start_angle)) % TWO_PI
        a0 = lo / r
        a1 = hi / r
        if not a0 <= d <= a1:
            # distance grows with the circular angle between p and the arc point
            e0 = abs(d - a0)
            e1 = abs(d - a1)
            d = a0 if min(e0, TWO_PI - e0) <= min(e1, TWO_PI - e1) else a1
        # |p - q|^2 = rho^2 + R^2 - 2 rho R cos(angle between them)
        da = phi - (self.start_angle + self._dir * d)
        return d * r, max(0.0, rho * rho + r * r - 2.0 * rho * r * math.cos(da))

    def offset(self, lateral: float) -> Arc:
        """Concentric arc ``lateral`` metres to starboard (+): radius ``R (1 - kappa lateral)``."""
        r = self.radius - self._dir * lateral
        if not r > 0.0:
            raise ValueError(
                f"offset {lateral} m collapses an arc of radius {self.radius} m (turn too tight)"
            )
        return Arc(self.center, r, self.start_angle, self.sweep)


Segment = Line | Arc


class Path:
    """A continuous chain of :class:`Line` and :class:`Arc` segments, parametrised by arc length.

    Raises ``ValueError`` if a segment does not start where the previous one ends (tolerance
    :data:`CONTINUITY_TOL`). A heading jump at a joint is allowed but gives a warning and
    ``smooth = False`` (such a path cannot be offset).
    """

    def __init__(
        self,
        segments: Sequence[Segment],
        *,
        base: Path | None = None,
        lateral: float = 0.0,
    ) -> None:
        if not segments:
            raise ValueError("a path needs at least one segment")
        self.segments: tuple[Segment, ...] = tuple(segments)
        self.smooth = True
        for i in range(1, len(self.segments)):
            a, b = self.segments[i - 1], self.segments[i]
            pe, ps = a.end_point, b.start_point
            gap = math.hypot(pe[0] - ps[0], pe[1] - ps[1])
            if gap > CONTINUITY_TOL:
                raise ValueError(
                    f"segment {i} starts {gap:.3g} m away from the end of segment {i - 1}"
                )
            jump = abs(wrap_pi(b.heading_at(0.0) - a.heading_at(a.length)))
            if jump > TANGENT_TOL:
                self.smooth = False
                warnings.warn(
                    f"heading jumps by {math.degrees(jump):.3g} deg at the start of segment {i}",
                    stacklevel=2,
                )
        starts = [0.0]
        for seg in self.segments:
            starts.append(starts[-1] + seg.length)
        self._starts: list[float] = starts
        self.length: float = starts[-1]
        """Total arc length [m]."""
        self._last = len(self.segments) - 1
        self.base: Path | None = base
        """The path this one was offset from (``None`` for an original path)."""
        self.lateral: float = lateral
        """Lateral offset [m, + = starboard] from :attr:`base` (0 for an original path)."""
        if base is not None and len(base.segments) != len(self.segments):
            raise ValueError("an offset path must have as many segments as its base")

    # --- evaluation -----------------------------------------------------------------------

    def _locate(self, s: float) -> tuple[Segment, float]:
        """Segment holding arc length ``s`` (clamped) and the arc length within it."""
        if s <= 0.0:
            return self.segments[0], 0.0
        if s >= self.length:
            seg = self.segments[self._last]
            return seg, seg.length
        i = bisect_right(self._starts, s) - 1
        return self.segments[i], s - self._starts[i]

    def point(self, s: float) -> Point:
        """Point [NED m] at arc length ``s`` [m], ``s`` clamped to ``[0, length]``."""
        seg, sa = self._locate(s)
        return seg.point_at(sa)

    def heading(self, s: float) -> float:
        """Tangent heading [rad] at arc length ``s`` (clamped)."""
        seg, sa = self._locate(s)
        return seg.heading_at(sa)

    def curvature(self, s: float) -> float:
        """Signed curvature [1/m] at ``s`` (+ = turning clockwise / to starboard). At a joint,
        the value of the segment that starts there."""
        seg, _ = self._locate(s)
        return seg.curvature

    # --- projection -----------------------------------------------------------------------

    def project(
        self, p: Point, s_hint: float | None = None, window: float = 20.0
    ) -> tuple[float, float]:
        """Closest point of the path to ``p``: returns ``(s, lateral)``.

        ``lateral`` [m] is the component of ``p - point(s)`` along the starboard normal at
        ``s`` (+ = ``p`` is to starboard of the path). Inside the path that is the signed
        distance; when the closest point is an end of the path, it is the cross-track error
        relative to the path's tangent extended beyond that end.

        With ``s_hint``, only ``[s_hint - window, s_hint + window]`` is searched (local,
        visits only the segments in the window); without it, the whole path.
        """
        x, y = p
        if s_hint is None:
            lo, hi = 0.0, self.length
            i0, i1 = 0, self._last
        else:
            lo = max(0.0, s_hint - window)
            hi = min(self.length, s_hint + window)
            if lo > hi:  # hint far outside the path: search at the nearer end
                lo = hi = 0.0 if s_hint < 0.0 else self.length
            starts = self._starts
            i0 = min(bisect_right(starts, lo) - 1, self._last)
            i1 = min(bisect_right(starts, hi) - 1, self._last)
        best_d2 = math.inf
        best_i = i0
        best_l = 0.0
        for i in range(i0, i1 + 1):
            seg = self.segments[i]
            s0 = self._starts[i]
            a = lo - s0
            b = hi - s0
            sa, d2 = seg.closest(x, y, 0.0 if a < 0.0 else a, seg.length if b > seg.length else b)
            if d2 < best_d2:
                best_d2, best_i, best_l = d2, i, sa
        seg = self.segments[best_i]
        qx, qy = seg.point_at(best_l)
        h = seg.heading_at(best_l)
        lateral = -(x - qx) * math.sin(h) + (y - qy) * math.cos(h)
        return self._starts[best_i] + best_l, lateral

    # --- offsets --------------------------------------------------------------------------

    def offset(self, lateral: float) -> Path:
        """Parallel path ``lateral`` metres to starboard (+) or port (-) of this one.

        Lines are shifted, arcs keep their centre and change radius to ``R (1 - kappa lateral)``.
        The result remembers this path as :attr:`base`; offsetting an offset path adds the
        offsets and keeps the original base. Raises ``ValueError`` if this path is not smooth
        or an arc would collapse.
        """
        if not self.smooth:
            raise ValueError("only a smooth (tangent-continuous) path can be offset")
        base = self.base if self.base is not None else self
        total = self.lateral + lateral
        return Path([seg.offset(total) for seg in base.segments], base=base, lateral=total)

    def segment_index(self, s: float) -> int:
        """Index of the segment holding arc length ``s`` (clamped)."""
        if s >= self.length:
            return self._last
        if s <= 0.0:
            return 0
        return bisect_right(self._starts, s) - 1

    def to_base(self, s: float) -> float:
        """Arc length on :attr:`base` [m] of the point of the base path on the same normal line
        as this path's point at ``s`` (identity for an original path)."""
        base = self.base
        if base is None:
            return s
        i = self.segment_index(s)
        sa = min(max(s - self._starts[i], 0.0), self.segments[i].length)
        return base._starts[i] + sa * base.segments[i].length / self.segments[i].length

    def from_base(self, s_base: float) -> float:
        """Inverse of :meth:`to_base`: this path's arc length for base arc length ``s_base``."""
        base = self.base
        if base is None:
            return s_base
        i = base.segment_index(s_base)
        sa = min(max(s_base - base._starts[i], 0.0), base.segments[i].length)
        return self._starts[i] + sa * self.segments[i].length / base.segments[i].length

    def speed_scale(self, s: float) -> float:
        """``ds_own / ds_base`` at this path's arc length ``s``: ``1 - kappa_base * lateral``.

        A vehicle on this path must move at ``v_base * speed_scale`` to keep pace with a
        virtual point moving at ``v_base`` along the base path (1 for an original path).
        """
        base = self.base
        if base is None:
            return 1.0
        i = self.segment_index(s)
        return 1.0 - base.segments[i].curvature * self.lateral

    def __repr__(self) -> str:
        return f"Path({len(self.segments)} segments, length={self.length:.3f} m)"


# --- construction ---------------------------------------------------------------------------


def lawnmower(
    start: Point,
    first_heading: float,
    leg_length: float,
    spacing: float,
    legs: int,
    turn: str = "left",
) -> Path:
    """Lawnmower of ``legs`` straight legs of ``leg_length`` [m], ``spacing`` [m] apart, joined
    by half circles of radius ``spacing / 2``.

    The first leg starts at ``start`` (NED m) with heading ``first_heading`` [rad]; the first
    turn is to ``turn`` ("left" = port = anticlockwise, "right" = starboard = clockwise) and
    the turns alternate after that, so the legs advance sideways to the ``turn`` side.
    """
    if turn not in ("left", "right"):
        raise ValueError(f"turn must be 'left' or 'right', got {turn!r}")
    if not leg_length > 0.0 or not spacing > 0.0 or legs < 1:
        raise ValueError("lawnmower needs leg_length > 0, spacing > 0 and legs >= 1")
    r = 0.5 * spacing
    direction = -1.0 if turn == "left" else 1.0  # +1 = clockwise
    segments: list[Segment] = []
    p = start
    h = first_heading
    for k in range(legs):
        end = (p[0] + leg_length * math.cos(h), p[1] + leg_length * math.sin(h))
        segments.append(Line(p, end))
        if k == legs - 1:
            break
        # centre on the turn side of the leg's end, start point at polar angle h -/+ pi/2
        nx, ny = -math.sin(h) * direction, math.cos(h) * direction
        center = (end[0] + r * nx, end[1] + r * ny)
        segments.append(Arc(center, r, wrap_pi(h - direction * 0.5 * math.pi), direction * math.pi))
        p = (center[0] + r * nx, center[1] + r * ny)
        h = wrap_pi(h + math.pi)
        direction = -direction
    return Path(segments)


FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
"""A float config value that must not be NaN or infinite (TOML can write ``nan``, ``inf``)."""


class LawnmowerConfig(Model):
    """Lawnmower path; the defaults are the seed paper's mission (first 3 legs, 120 m legs
    60 m apart, start in the north-east corner of a 120 m box heading west, turning south)."""

    start: tuple[FiniteFloat, FiniteFloat] = Field(
        (120.0, 120.0), description="first leg start [NED m]"
    )
    heading_deg: FiniteFloat = Field(
        270.0, description="first leg heading [deg, 0 = N, clockwise]"
    )
    leg_length: FiniteFloat = Field(120.0, gt=0, description="length of each leg [m]")
    spacing: FiniteFloat = Field(
        60.0, gt=0, description="distance between legs [m] (= turn diameter)"
    )
    legs: int = Field(3, ge=1, description="number of legs")
    turn: Literal["left", "right"] = Field("left", description="direction of the first turn")


class LineConfig(Model):
    """A :class:`Line`; a degenerate one (shorter than :data:`MIN_SEGMENT_LENGTH`) is refused."""

    type: Literal["line"]
    start: tuple[FiniteFloat, FiniteFloat] = Field(description="start point [NED m]")
    end: tuple[FiniteFloat, FiniteFloat] = Field(description="end point [NED m]")

    def segment(self) -> Line:
        return Line(self.start, self.end)

    @model_validator(mode="after")
    def _buildable(self) -> LineConfig:
        self.segment()  # the segment's own checks; a ValueError becomes a validation error
        return self


class ArcConfig(Model):
    """An :class:`Arc`; a degenerate one (zero sweep or length) is refused."""

    type: Literal["arc"]
    center: tuple[FiniteFloat, FiniteFloat] = Field(description="centre [NED m]")
    radius: FiniteFloat = Field(gt=0, description="radius [m]")
    start_deg: FiniteFloat = Field(
        description="polar angle of the start point about the centre [deg, measured as a heading]"
    )
    sweep_deg: FiniteFloat = Field(
        description="signed sweep [deg], + = clockwise, not 0", ge=-360, le=360
    )

    def segment(self) -> Arc:
        return Arc(self.center, self.radius, math.radians(self.start_deg),
                   math.radians(self.sweep_deg))

    @model_validator(mode="after")
    def _buildable(self) -> ArcConfig:
        self.segment()  # the segment's own checks; a ValueError becomes a validation error
        return self


SegmentConfig = Annotated[LineConfig | ArcConfig, Field(discriminator="type")]


class PathConfig(Model):
    """Mission path (TOML section): exactly one of ``lawnmower`` or ``segments``."""

    lawnmower: LawnmowerConfig | None = None
    segments: list[SegmentConfig] | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> PathConfig:
        if (self.lawnmower is None) == (self.segments is None):
            raise ValueError("give exactly one of 'lawnmower' or 'segments'")
        if self.segments is not None and not self.segments:
            raise ValueError("'segments' must not be empty")
        with warnings.catch_warnings():  # a corner is refused below, with its reason
            warnings.simplefilter("ignore")
            path = path_from_config(self)  # a gap between segments raises ValueError
        if not path.smooth:
            raise ValueError("the path has a corner (the heading jumps between two segments); "
                             "the leaders' offset paths need a tangent-continuous path: join "
                             "the lines with arcs")
        return self


def path_from_config(cfg: PathConfig) -> Path:
    """Build the :class:`Path` described by a :class:`PathConfig`."""
    if cfg.lawnmower is not None:
        lm = cfg.lawnmower
        return lawnmower(
            lm.start, math.radians(lm.heading_deg), lm.leg_length, lm.spacing, lm.legs, lm.turn
        )
    assert cfg.segments is not None
    return Path([sc.segment() for sc in cfg.segments])
