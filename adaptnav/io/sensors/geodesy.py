"""Geodetic coordinates (WGS-84) to a local tangent frame (east, north, up) at a chosen origin.

A position meter's fix in latitude, longitude and ellipsoidal height becomes the book's coordinate
measurement on independent axes (east and north, optionally up) by the exact transformation
geodetic -> Earth-centred Earth-fixed -> local east-north-up at the origin:

    X = (N + h) cos(phi) cos(lambda),  Y = (N + h) cos(phi) sin(lambda),  Z = (N (1 - e^2) + h) sin(phi),
    N = a / sqrt(1 - e^2 sin^2 phi)   (the prime-vertical radius of curvature),

then the rotation of ``(X - X0, Y - Y0, Z - Z0)`` into the origin's east, north and up directions.
"""

from __future__ import annotations

import math
from typing import NamedTuple

A = 6_378_137.0
"""WGS-84 semi-major axis, m."""
F = 1.0 / 298.257223563
"""WGS-84 flattening."""
E2 = F * (2.0 - F)
"""First eccentricity squared."""


def geodetic_to_ecef(lat_deg: float, lon_deg: float, h: float) -> tuple[float, float, float]:
    """Earth-centred Earth-fixed coordinates (m) of a geodetic point (degrees, metres above the ellipsoid)."""
    phi, lam = math.radians(lat_deg), math.radians(lon_deg)
    sin_phi = math.sin(phi)
    n = A / math.sqrt(1.0 - E2 * sin_phi * sin_phi)
    return ((n + h) * math.cos(phi) * math.cos(lam), (n + h) * math.cos(phi) * math.sin(lam),
            (n * (1.0 - E2) + h) * sin_phi)


class ENU(NamedTuple):
    east: float
    north: float
    up: float


class LocalTangentFrame:
    """East, north, up (m) relative to an origin on the WGS-84 ellipsoid."""

    def __init__(self, lat_deg: float, lon_deg: float, h: float = 0.0) -> None:
        if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 360.0 and math.isfinite(h)):
            raise ValueError(f"origin {lat_deg}, {lon_deg}, {h} is not a geodetic position")
        self.origin = (lat_deg, lon_deg, h)
        self._x0 = geodetic_to_ecef(lat_deg, lon_deg, h)
        phi, lam = math.radians(lat_deg), math.radians(lon_deg)
        sp, cp, sl, cl = math.sin(phi), math.cos(phi), math.sin(lam), math.cos(lam)
        self._rows = ((-sl, cl, 0.0), (-sp * cl, -sp * sl, cp), (cp * cl, cp * sl, sp))

    def enu(self, lat_deg: float, lon_deg: float, h: float = 0.0) -> ENU:
        """The point's east, north and up coordinates in this frame."""
        x, y, z = geodetic_to_ecef(lat_deg, lon_deg, h)
        d = (x - self._x0[0], y - self._x0[1], z - self._x0[2])
        e, n, u = (r[0] * d[0] + r[1] * d[1] + r[2] * d[2] for r in self._rows)
        return ENU(e, n, u)
