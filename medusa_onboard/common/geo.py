"""Local NED metres <-> WGS-84 latitude/longitude around a mission origin.

The local frame is flat-earth, equirectangular: x [m] north = R_N * (lat - lat0),
y [m] east = R_E * cos(lat0) * (lon - lon0), with R_N (meridian) and R_E (prime vertical)
the WGS-84 radii of curvature at the origin latitude. The map is linear, so a round trip
local -> lat/lon -> local is exact to float rounding, and every program that uses the same
origin (world, vehicles, ground station) agrees on positions exactly.

Accuracy against true geometry: distances along the two axes through the origin are right
to 1 mm at 1 km (the error grows with the square of the distance). Away from the axes the
frame departs from the tangent plane (exact ECEF -> ENU) by about d^2 tan(lat0) / (2 R) at
distance d; worst case measured at Lisbon's latitude: 1.6 mm at 150 m (the 120 m x 120 m
trial area), 7 cm at 1 km, 0.28 m at 2 km. So it is cm-accurate within about 500 m of the
origin: put the origin near the mission area. MAVLink carries lat/lon as integers of
1e-7 deg, a quantisation of 1.1 cm north and 0.87 cm east there.

Default origin: Parque das Nacoes, Lisbon (38.7634 N, 9.0946 W), where the seed paper's sea
trial took place (REFERENCE.md section 7).
"""

from __future__ import annotations

import math

from pydantic import Field

from medusa_onboard.common.config import Model

WGS84_A = 6378137.0
"""WGS-84 semi-major axis [m]."""
WGS84_F = 1.0 / 298.257223563
"""WGS-84 flattening."""
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
"""WGS-84 first eccentricity squared."""

DEG = math.pi / 180.0


class GeoOrigin(Model):
    """Geographic origin of the local NED frame (WGS-84, degrees)."""

    lat: float = Field(38.7634, ge=-85.0, le=85.0, description="origin latitude [deg, N > 0]")
    lon: float = Field(-9.0946, ge=-180.0, le=180.0, description="origin longitude [deg, E > 0]")


def radii_of_curvature(lat_deg: float) -> tuple[float, float]:
    """WGS-84 radii of curvature at a latitude: (meridian R_N, prime vertical R_E) [m]."""
    s = math.sin(lat_deg * DEG)
    w2 = 1.0 - WGS84_E2 * s * s
    r_e = WGS84_A / math.sqrt(w2)
    r_n = r_e * (1.0 - WGS84_E2) / w2
    return r_n, r_e


def _wrap_deg(a: float) -> float:
    """Wrap an angle in degrees to [-180, 180)."""
    return (a + 180.0) % 360.0 - 180.0


class LocalFrame:
    """Flat-earth conversions around one :class:`GeoOrigin` (see the module docstring).

    x is north and y east in metres; latitudes and longitudes in degrees (WGS-84).
    """

    __slots__ = ("origin", "lat0", "lon0", "m_per_deg_lat", "m_per_deg_lon")

    def __init__(self, origin: GeoOrigin | None = None) -> None:
        self.origin = origin if origin is not None else GeoOrigin()
        self.lat0 = self.origin.lat
        self.lon0 = self.origin.lon
        r_n, r_e = radii_of_curvature(self.lat0)
        self.m_per_deg_lat = r_n * DEG
        self.m_per_deg_lon = r_e * math.cos(self.lat0 * DEG) * DEG

    def to_latlon(self, x: float, y: float) -> tuple[float, float]:
        """Local (x north, y east) [m] -> (lat, lon) [deg]; lon wrapped to [-180, 180)."""
        return (
            self.lat0 + x / self.m_per_deg_lat,
            _wrap_deg(self.lon0 + y / self.m_per_deg_lon),
        )

    def to_local(self, lat: float, lon: float) -> tuple[float, float]:
        """(lat, lon) [deg] -> local (x north, y east) [m]; safe across the antimeridian."""
        return (
            (lat - self.lat0) * self.m_per_deg_lat,
            _wrap_deg(lon - self.lon0) * self.m_per_deg_lon,
        )

    def to_latlon_e7(self, x: float, y: float) -> tuple[int, int]:
        """Local (x, y) [m] -> (lat, lon) as MAVLink integers [1e-7 deg], rounded."""
        lat, lon = self.to_latlon(x, y)
        return round(lat * 1e7), round(lon * 1e7)

    def from_latlon_e7(self, lat_e7: int, lon_e7: int) -> tuple[float, float]:
        """MAVLink (lat, lon) [1e-7 deg] -> local (x north, y east) [m]."""
        return self.to_local(lat_e7 * 1e-7, lon_e7 * 1e-7)
