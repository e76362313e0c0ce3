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
