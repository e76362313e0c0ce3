"""Local east-north-up (ENU) frames <-> WGS-84 latitude, longitude and height, via pymap3d.

A scenario's world frame is the ENU tangent plane at its :class:`GeoOrigin` (x east,
y north, z up, metres). An SDSM carries a reference position (the sender's, in
lat/lon/elevation) and object offsets in the ENU frame *at that reference position*;
:meth:`GeoOrigin.enu_to_enu` moves points between two such frames exactly (through
ECEF), so a receiver with another origin gets the same physical point back.

Heights: J2735 Elevation is "above the WGS-84 ellipsoid"; pymap3d works with ellipsoid
heights too, so ``alt_m`` is ellipsoidal everywhere here.

The frames' axes differ in direction by the meridian convergence (about
``distance / R * tan(lat)``, 5e-5 rad at 300 m and 45 deg): headings are not rotated
between frames, an error far below the 0.0125 deg J2735 heading step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pymap3d

from coopdrive.v2x.errors import V2XValueError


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

    def enu_to_geodetic(self, east, north, up=0.0):
        """(lat [deg], lon [deg], alt [m]) of ENU points (scalars or arrays, metres)."""
        lat, lon, alt = pymap3d.enu2geodetic(
            east, north, up, self.lat_deg, self.lon_deg, self.alt_m, deg=True
        )
        return lat, lon, alt

    def geodetic_to_enu(self, lat_deg, lon_deg, alt_m=0.0):
        """(east, north, up) [m] of geodetic points in this origin's ENU frame."""
        e, n, u = pymap3d.geodetic2enu(
            lat_deg, lon_deg, alt_m, self.lat_deg, self.lon_deg, self.alt_m, deg=True
        )
        return e, n, u

    def moved_to(self, east: float, north: float, up: float = 0.0) -> "GeoOrigin":
        """The origin of the ENU frame whose origin is at ENU point (east, north, up) here."""
        lat, lon, alt = self.enu_to_geodetic(east, north, up)
        return GeoOrigin(float(lat), float(lon), float(alt))

    def enu_to_enu(self, other: "GeoOrigin", east, north, up=0.0):
        """ENU points of this frame expressed in the ENU frame of ``other``."""
        x, y, z = pymap3d.enu2ecef(east, north, up, self.lat_deg, self.lon_deg, self.alt_m, deg=True)
        return pymap3d.ecef2enu(x, y, z, other.lat_deg, other.lon_deg, other.alt_m, deg=True)


class Pose(NamedTuple):
    """A pose (estimate) in the world frame, e.g. a receiver's GNSS fix and heading."""

    x_m: float  # [m] east
    y_m: float  # [m] north
    heading_rad: float  # [rad] counter-clockwise from east
    z_m: float = 0.0  # [m] up, relative to the geo origin's height
