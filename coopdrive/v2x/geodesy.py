"""Local east-north-up (ENU) frames <-> WGS-84 latitude, longitude and height: pymap3d's
arithmetic, bit for bit, with each origin's constant terms computed once.

A scenario's world frame is the ENU tangent plane at its :class:`GeoOrigin` (x east,
y north, z up, metres). An SDSM carries a reference position (the sender's, in
lat/lon/elevation) and object offsets in the ENU frame *at that reference position*;
:meth:`GeoOrigin.enu_to_enu` moves points between two such frames exactly (through
ECEF), so a receiver with another origin gets the same physical point back.

Speed: every SDSM sent and every BSM sent or received converts points, and pymap3d
recomputes the origin's ECEF position and sines, the ellipsoid and its branch masks
on every call (~0.2 ms each). :class:`GeoOrigin` keeps the origin's terms (computed by
pymap3d's own functions) and runs the remaining steps of pymap3d's formulas with the
same numpy operations in the same order, so the results are pymap3d's to the last bit
(a test compares both on seeded random points); where pymap3d takes one of its special
branches (a point on the polar axis or the Earth's centre, within float precision of
a pole, below the ellipsoid) it is called instead.

Heights: J2735 Elevation is "above the WGS-84 ellipsoid"; pymap3d works with ellipsoid
heights too, so ``alt_m`` is ellipsoidal everywhere here.

The frames' axes differ in direction by the meridian convergence (about
``distance / R * tan(lat)``, 5e-5 rad at 300 m and 45 deg): headings are not rotated
between frames, an error far below the 0.0125 deg J2735 heading step.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pymap3d

from coopdrive.v2x.errors import V2XValueError

_A = 6378137.0  # [m] WGS-84 semi-major axis, as pymap3d's Ellipsoid "wgs84"
_B = 6356752.31424518  # [m] its semi-minor axis
_E = np.sqrt(_A**2 - _B**2)  # [m] linear eccentricity, as pymap3d.ecef2geodetic computes it
_POLE_GUARD = math.pi / 2 - np.finfo(np.float64).eps  # [rad] pymap3d's patch limit of the reduced latitude


class _Frame(NamedTuple):
    """An origin's terms of pymap3d's formulas (each computed as pymap3d does)."""

    sin_lat: np.float64
    cos_lat: np.float64
    sin_lon: np.float64
    cos_lon: np.float64
    x0: float  # [m] ECEF of the origin
    y0: float
    z0: float


@dataclass(frozen=True)
class GeoOrigin:
    """The geodetic point at the origin of a local ENU frame."""

    lat_deg: float  # [deg] WGS-84 latitude, -90..90
    lon_deg: float  # [deg] WGS-84 longitude, -180..180
    alt_m: float = 0.0  # [m] height above the WGS-84 ellipsoid

    def __post_init__(self) -> None:
        if not (-90.0 <= self.lat_deg <= 90.0):
            raise V2XValueError(f"lat_deg={self.lat_deg!r} out of -90..90", "lat_deg")
        if not (-180.0 <= self.lon_deg <= 180.0):
            raise V2XValueError(f"lon_deg={self.lon_deg!r} out of -180..180", "lon_deg")
        if not np.isfinite(self.alt_m):
            raise V2XValueError(f"alt_m={self.alt_m!r} is not finite", "alt_m")

    @functools.cached_property
    def _frame(self) -> _Frame:
        # (cached_property writes the instance's __dict__ directly, which a frozen dataclass allows)
        lat, lon = np.radians(self.lat_deg), np.radians(self.lon_deg)
        x0, y0, z0 = pymap3d.geodetic2ecef(self.lat_deg, self.lon_deg, self.alt_m, deg=True)
        return _Frame(np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon), x0, y0, z0)

    def enu_to_ecef(self, east, north, up=0.0):
        """ECEF (x, y, z) [m] of ENU points (``pymap3d.enu2ecef``)."""
        f = self._frame
        t = f.cos_lat * up - f.sin_lat * north
        w = f.sin_lat * up + f.cos_lat * north
        u = f.cos_lon * t - f.sin_lon * east
        v = f.sin_lon * t + f.cos_lon * east
        return f.x0 + u, f.y0 + v, f.z0 + w

    def ecef_to_enu(self, x, y, z):
        """ENU (east, north, up) [m] of ECEF points (``pymap3d.ecef2enu``)."""
        f = self._frame
        u, v, w = x - f.x0, y - f.y0, z - f.z0
        t = f.cos_lon * u + f.sin_lon * v
        east = -f.sin_lon * u + f.cos_lon * v
        up = f.cos_lat * t + f.sin_lat * w
        north = -f.sin_lat * t + f.cos_lat * w
        return east, north, up

    def enu_to_geodetic(self, east, north, up=0.0):
        """(lat [deg], lon [deg], alt [m]) of ENU points (scalars or arrays, metres)."""
        return ecef_to_geodetic(*self.enu_to_ecef(east, north, up))

    def geodetic_to_enu(self, lat_deg, lon_deg, alt_m=0.0):
        """(east, north, up) [m] of geodetic points in this origin's ENU frame."""
        return self.ecef_to_enu(*geodetic_to_ecef(lat_deg, lon_deg, alt_m))

    def moved_to(self, east: float, north: float, up: float = 0.0) -> "GeoOrigin":
        """The origin of the ENU frame whose origin is at ENU point (east, north, up) here."""
        lat, lon, alt = self.enu_to_geodetic(east, north, up)
        return GeoOrigin(float(lat), float(lon), float(alt))

    def enu_to_enu(self, other: "GeoOrigin", east, north, up=0.0):
        """ENU points of this frame expressed in the ENU frame of ``other``."""
        return other.ecef_to_enu(*self.enu_to_ecef(east, north, up))


def geodetic_to_ecef(lat_deg, lon_deg, alt_m=0.0):
    """ECEF (x, y, z) [m] of WGS-84 points (``pymap3d.geodetic2ecef``, degrees)."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    n = _A**2 / np.hypot(_A * np.cos(lat), _B * np.sin(lat))  # prime vertical radius of curvature
    x = (n + alt_m) * np.cos(lat) * np.cos(lon)
    y = (n + alt_m) * np.cos(lat) * np.sin(lon)
    z = (n * (_B / _A) ** 2 + alt_m) * np.sin(lat)
    return x, y, z


def ecef_to_geodetic(x, y, z):
    """(lat [deg], lon [deg], alt [m]) of ECEF points (``pymap3d.ecef2geodetic``: You
    (2000), no iterations)."""
    x, y, z = np.asarray(x), np.asarray(y), np.asarray(z)
    r = np.sqrt(x**2 + y**2 + z**2)
    u = np.sqrt(0.5 * (r**2 - _E**2) + 0.5 * np.hypot(r**2 - _E**2, 2 * _E * z))  # eqn. 4a
    hxy = np.hypot(x, y)
    huE = np.hypot(u, _E)
    # pymap3d's branch for the polar axis and the centre: its isclose(., 0), i.e. |.| <= 1e-8 m
    if (np.abs(u) <= 1e-8).any() or (np.abs(hxy) <= 1e-8).any():
        return pymap3d.ecef2geodetic(x, y, z, deg=True)
    beta = np.arctan(huE / u * z / hxy)  # eqn. 4b
    beta = beta + ((_B * u - _A * huE + _E**2) * np.sin(beta)) / (_A * huE * 1 / np.cos(beta) - _E**2 * np.cos(beta))
    inside = x**2 / _A**2 + y**2 / _A**2 + z**2 / _B**2 < 1
    if (np.abs(beta) >= _POLE_GUARD).any() or inside.any():  # pymap3d's pole patch, negated heights
        return pymap3d.ecef2geodetic(x, y, z, deg=True)
    lat = np.arctan(_A / _B * np.tan(beta))  # eqn. 4c
    lon = np.arctan2(y, x)
    alt = np.hypot(z - _B * np.sin(beta), hxy - _A * np.cos(beta))  # eqn. 7
    return np.degrees(lat), np.degrees(lon), alt


class Pose(NamedTuple):
    """A pose (estimate) in the world frame, e.g. a receiver's GNSS fix and heading."""

    x_m: float  # [m] east
    y_m: float  # [m] north
    heading_rad: float  # [rad] counter-clockwise from east
    z_m: float = 0.0  # [m] up, relative to the geo origin's height
