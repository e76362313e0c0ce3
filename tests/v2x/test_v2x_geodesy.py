"""ENU <-> geodetic through pymap3d, and moving points between ENU frames."""

from __future__ import annotations

import numpy as np
import pymap3d
import pytest

from coopdrive.v2x.errors import V2XValueError
from coopdrive.v2x.geodesy import GeoOrigin

ORIGIN = GeoOrigin(42.2808, -83.7430, 250.0)


def test_round_trip_enu_geodetic():
    e = np.array([0.0, 120.5, -350.2, 1000.0])
    n = np.array([0.0, -80.1, 42.0, 1000.0])
    u = np.array([0.0, 1.5, -2.0, 10.0])
    lat, lon, alt = ORIGIN.enu_to_geodetic(e, n, u)
    back = ORIGIN.geodetic_to_enu(lat, lon, alt)
    np.testing.assert_allclose(np.stack(back), np.stack([e, n, u]), atol=1e-6)


def test_matches_pymap3d_and_known_scale():
    lat, lon, alt = ORIGIN.enu_to_geodetic(0.0, 111.0, 0.0)
    assert (lat, lon, alt) == pymap3d.enu2geodetic(0.0, 111.0, 0.0, 42.2808, -83.7430, 250.0)
    assert lat - 42.2808 == pytest.approx(111.0 / 111_100, rel=0.01)  # about 1e-3 deg per 111 m
    assert lon == pytest.approx(-83.7430, abs=1e-9)


def test_enu_to_enu_is_the_same_physical_point():
    rsu = ORIGIN.moved_to(30.0, -40.0, 5.0)
    e, n, u = ORIGIN.enu_to_enu(rsu, 130.0, 60.0, 5.0)
    assert (float(e), float(n), float(u)) == pytest.approx((100.0, 100.0, 0.0), abs=0.01)
    back = rsu.enu_to_enu(ORIGIN, e, n, u)
    assert np.allclose(back, (130.0, 60.0, 5.0), atol=1e-6)


def test_bad_origins():
    with pytest.raises(V2XValueError, match=r"^lat_deg=91\.0 out of -90\.\.90$"):
        GeoOrigin(91.0, 0.0)
    with pytest.raises(V2XValueError, match=r"^lon_deg=-181\.0 out of -180\.\.180$"):
        GeoOrigin(0.0, -181.0)


def _bits_equal(ours, theirs) -> bool:
    return all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(ours, theirs, strict=True))


def test_conversions_are_pymap3ds_to_the_last_bit():
    """Seeded origins all over the globe, points within 5 km, as arrays and as scalars:
    the cached-origin formulas give pymap3d's floats exactly (so quantised J2735
    positions cannot move)."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        o = GeoOrigin(float(rng.uniform(-89.0, 89.0)), float(rng.uniform(-180.0, 180.0)), float(rng.uniform(0.0, 3000.0)))
        other = GeoOrigin(*(float(v) for v in o.enu_to_geodetic(*rng.uniform(-300.0, 300.0, 2), 6.0)))
        e, n, u = rng.uniform(-5000.0, 5000.0, (3, 30)) / np.array([[1.0], [1.0], [50.0]])
        for point in ((e, n, u), (float(e[0]), float(n[0]), 0.0)):
            geo = pymap3d.enu2geodetic(*point, o.lat_deg, o.lon_deg, o.alt_m)
            assert _bits_equal(o.enu_to_geodetic(*point), geo)
            assert _bits_equal(o.geodetic_to_enu(*geo), pymap3d.geodetic2enu(*geo, o.lat_deg, o.lon_deg, o.alt_m))
            ecef = pymap3d.enu2ecef(*point, o.lat_deg, o.lon_deg, o.alt_m)
            assert _bits_equal(o.enu_to_enu(other, *point),
                               pymap3d.ecef2enu(*ecef, other.lat_deg, other.lon_deg, other.alt_m))


def test_pymap3ds_special_branches_are_its_own():
    pole = GeoOrigin(90.0, 0.0, 0.0)  # the polar axis
    assert _bits_equal(pole.enu_to_geodetic(0.0, 0.0, 10.0), pymap3d.enu2geodetic(0.0, 0.0, 10.0, 90.0, 0.0, 0.0))
    low = GeoOrigin(31.5, 35.5, -430.0)  # below the ellipsoid: negative heights
    point = (np.array([10.0, -20.0]), np.array([5.0, 7.0]), np.array([0.0, 1.0]))
    lat, lon, alt = low.enu_to_geodetic(*point)
    assert _bits_equal((lat, lon, alt), pymap3d.enu2geodetic(*point, 31.5, 35.5, -430.0))
    assert alt[0] == pytest.approx(-430.0, abs=0.01)
