"""Local NED <-> WGS-84 conversions (medusa_onboard.common.geo)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from medusa_onboard.common.config import ConfigError, validate
from medusa_onboard.common.geo import WGS84_A, WGS84_E2, GeoOrigin, LocalFrame

FRAME = LocalFrame()


def _ecef(lat: float, lon: float) -> tuple[float, float, float]:
    la, lo = math.radians(lat), math.radians(lon)
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * math.sin(la) ** 2)
    return (
        n * math.cos(la) * math.cos(lo),
        n * math.cos(la) * math.sin(lo),
        n * (1.0 - WGS84_E2) * math.sin(la),
    )


def _tangent_plane(frame: LocalFrame, lat: float, lon: float) -> tuple[float, float]:
    """Exact north/east [m] of (lat, lon) in the tangent plane at the frame's origin."""
    la, lo = math.radians(frame.lat0), math.radians(frame.lon0)
    p0, p = _ecef(frame.lat0, frame.lon0), _ecef(lat, lon)
    dx, dy, dz = (a - b for a, b in zip(p, p0, strict=True))
    east = -math.sin(lo) * dx + math.cos(lo) * dy
    north = -math.sin(la) * math.cos(lo) * dx - math.sin(la) * math.sin(lo) * dy + math.cos(la) * dz
    return north, east


def test_default_origin_is_parque_das_nacoes() -> None:
    assert FRAME.to_latlon(0.0, 0.0) == pytest.approx((38.7634, -9.0946), abs=1e-12)


def test_one_degree_of_latitude_is_about_111_km() -> None:
    x, y = FRAME.to_local(FRAME.lat0 + 1.0, FRAME.lon0)
    assert x == pytest.approx(111_000.0, rel=2e-3)
    assert y == pytest.approx(0.0, abs=1e-9)
    # a degree of longitude shrinks with cos(latitude)
    _, y = FRAME.to_local(FRAME.lat0, FRAME.lon0 + 1.0)
    assert y == pytest.approx(111_320.0 * math.cos(math.radians(FRAME.lat0)), rel=3e-3)


def test_axes_north_is_latitude_east_is_longitude() -> None:
    lat, lon = FRAME.to_latlon(100.0, 0.0)
    assert lat > FRAME.lat0 and lon == pytest.approx(FRAME.lon0, abs=1e-12)
    lat, lon = FRAME.to_latlon(0.0, 100.0)
    assert lon > FRAME.lon0 and lat == pytest.approx(FRAME.lat0, abs=1e-12)


@given(
    x=st.floats(-5000.0, 5000.0),
    y=st.floats(-5000.0, 5000.0),
    lat0=st.floats(-80.0, 80.0),
    lon0=st.floats(-180.0, 180.0),
)
def test_round_trip_is_exact(x: float, y: float, lat0: float, lon0: float) -> None:
    frame = LocalFrame(GeoOrigin(lat=lat0, lon=lon0))
    lat, lon = frame.to_latlon(x, y)
    assert -180.0 <= lon < 180.0
    x2, y2 = frame.to_local(lat, lon)
    assert x2 == pytest.approx(x, abs=1e-6)
    assert y2 == pytest.approx(y, abs=1e-6)


def test_mavlink_integer_round_trip_within_quantisation() -> None:
    for x, y in [(0.0, 0.0), (60.0, -60.0), (-123.4, 987.6), (1500.0, 1500.0)]:
        x2, y2 = FRAME.from_latlon_e7(*FRAME.to_latlon_e7(x, y))
        assert abs(x2 - x) <= 0.5 * 1e-7 * FRAME.m_per_deg_lat + 1e-9  # 5.6 mm
        assert abs(y2 - y) <= 0.5 * 1e-7 * FRAME.m_per_deg_lon + 1e-9  # 4.4 mm


def test_accuracy_against_the_exact_tangent_plane() -> None:
    """The documented error budget: < 2 mm at 150 m, < 8 cm at 1 km from the origin."""
    for d, tol in [(150.0, 0.002), (1000.0, 0.08)]:
        for k in range(16):
            a = 2.0 * math.pi * k / 16
            x, y = d * math.cos(a), d * math.sin(a)
            n, e = _tangent_plane(FRAME, *FRAME.to_latlon(x, y))
            assert math.hypot(n - x, e - y) < tol


def test_antimeridian() -> None:
    frame = LocalFrame(GeoOrigin(lat=0.0, lon=179.9999))
    lat, lon = frame.to_latlon(0.0, 50.0)
    assert lon < -179.0
    assert frame.to_local(lat, lon)[1] == pytest.approx(50.0, abs=1e-6)


def test_origin_validated() -> None:
    with pytest.raises(ConfigError, match="lat"):
        validate(GeoOrigin, {"lat": 95.0}, "mission.toml", "origin")
