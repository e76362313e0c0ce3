"""J2735 <-> SI conversions: steps, rounding, unavailable codes, saturation, errors."""

from __future__ import annotations

import math

import pytest

from coopdrive.v2x import units as U
from coopdrive.v2x.errors import V2XValueError


@pytest.mark.parametrize("theta_deg, j2735", [
    (0.0, 7200),      # east = 90 deg from north
    (90.0, 0),        # north
    (180.0, 21600),   # west = 270 deg
    (-90.0, 14400),   # south = 180 deg
    (45.0, 3600),     # north-east
    (89.99, 1),       # 0.01 deg east of north = 0.8 of a 0.0125 deg step
    (90.004, 0),      # 359.996 deg: the nearest step is 360 deg, which wraps to 0
])
def test_heading_world_to_j2735(theta_deg, j2735):
    assert U.heading_to_j2735(math.radians(theta_deg)) == j2735


def test_heading_wraps_and_unavailable():
    assert U.heading_to_j2735(math.radians(90.0 + 0.001)) == 0  # 359.999 deg rounds to 360 = 0
    assert U.heading_to_j2735(math.radians(90.0 - 360.0)) == 0
    assert U.heading_to_j2735(None) == 28800
    assert U.heading_from_j2735(28800) is None
    assert U.heading_from_j2735(7200) == pytest.approx(0.0)
    assert U.heading_from_j2735(0) == pytest.approx(math.pi / 2)
    assert U.heading_from_j2735(14400) == pytest.approx(-math.pi / 2)
    assert U.heading_from_j2735(21600) == pytest.approx(-math.pi)  # [-pi, pi)


def test_heading_round_trip_within_half_step():
    half = math.radians(0.0125 / 2)
    for k in range(-3600, 3600):
        theta = k * 0.001
        back = U.heading_from_j2735(U.heading_to_j2735(theta))
        assert abs(U.wrap_angle(back - theta)) <= half + 1e-12


def test_heading_errors_name_the_field():
    with pytest.raises(V2XValueError, match=r"^objects\[2\]\.detObjCommon\.heading=28801 out of 0\.\.28800$"):
        U.heading_from_j2735(28801, "objects[2].detObjCommon.heading")
    with pytest.raises(V2XValueError, match=r"^heading=nan is not a finite number$"):
        U.heading_to_j2735(float("nan"))


def test_quantisation_rounds_half_away_from_zero():
    assert U.OBJECT_DISTANCE.to_j2735(0.05) == 1
    assert U.OBJECT_DISTANCE.to_j2735(-0.05) == -1
    assert U.OBJECT_DISTANCE.to_j2735(0.3) == 3  # 2.9999999999999996 before rounding
    assert U.OBJECT_DISTANCE.to_j2735(-3276.7) == -32767
    assert U.SPEED.to_j2735(12.34) == 617


def test_speed_saturates_high_and_rejects_negative():
    assert U.SPEED.to_j2735(163.8) == 8190
    assert U.SPEED.to_j2735(500.0) == 8190  # "163.8 m/s or more"
    assert U.SPEED.to_j2735(None) == 8191
    assert U.SPEED.from_j2735(8191) is None
    with pytest.raises(V2XValueError, match=r"^speed=-1 m/s out of 0\.\.163\.8 m/s \(Speed 0\.\.8190\)$"):
        U.SPEED.to_j2735(-1.0, "speed")


def test_distance_has_no_saturating_value():
    with pytest.raises(V2XValueError, match=r"^objects\[0\]\.detObjCommon\.pos\.offsetX=3300 m out of "
                                            r"-3276\.7\.\.3276\.7 m \(ObjectDistance -32767\.\.32767\)$"):
        U.OBJECT_DISTANCE.to_j2735(3300.0, "objects[0].detObjCommon.pos.offsetX")
    with pytest.raises(V2XValueError, match="a value is required"):
        U.OBJECT_DISTANCE.to_j2735(None, "offsetX")


def test_saturating_elements():
    assert U.ELEVATION.to_j2735(7000.0) == 61439
    assert U.ELEVATION.to_j2735(-500.0) == -4095
    assert U.ELEVATION.to_j2735(None) == -4096
    assert U.ACCELERATION.to_j2735(30.0) == 2000 and U.ACCELERATION.to_j2735(-30.0) == -2000
    assert U.ACCELERATION.to_j2735(None) == 2001
    assert U.VERTICAL_ACCELERATION.to_j2735(None) == -127
    assert U.VERTICAL_ACCELERATION.to_j2735(100.0) == 127
    assert U.SEMI_AXIS.to_j2735(20.0) == 254 and U.SEMI_AXIS.to_j2735(None) == 255
    assert U.STEERING_ANGLE.to_j2735(math.radians(400)) == 126


def test_non_saturating_elements_raise():
    for q, x in [(U.YAW_RATE, 10.0), (U.VEHICLE_WIDTH, 11.0), (U.VEHICLE_HEIGHT, 6.5),
                 (U.SIZE_VALUE, 103.0), (U.MEASUREMENT_TIME, 1.6), (U.LATITUDE, 91.0)]:
        with pytest.raises(V2XValueError, match=q.name):
            q.to_j2735(x)


def test_longitude_wraps_to_the_antimeridian():
    assert U.longitude_to_j2735(-180.0) == 1800000000
    assert U.longitude_to_j2735(190.0) == -1700000000
    assert U.longitude_to_j2735(None) == 1800000001


def test_classification_confidence():
    assert U.classification_to_j2735(0.904) == 90
    assert U.classification_to_j2735(None) == 0
    assert U.classification_from_j2735(101) is None
    assert U.classification_from_j2735(65) == pytest.approx(0.65)
    with pytest.raises(V2XValueError, match=r"objTypeCfd=1\.5 "):
        U.classification_to_j2735(1.5)


@pytest.mark.parametrize("sigma, name", [
    (None, "unavailable"), (0.0, "a1cm"), (0.01, "a1cm"), (0.011, "a2cm"), (0.3, "a50cm"),
    (0.5, "a50cm"), (0.51, "a1m"), (499.0, "a500m"), (501.0, "unavailable"),
])
def test_position_confidence_is_the_smallest_bound_not_below_sigma(sigma, name):
    assert U.POSITION_CONFIDENCE.from_sigma(sigma) == name


def test_heading_confidence_handles_the_non_monotone_last_entry():
    # prec0-0125deg (index 7) is coarser than prec0-01deg (index 6)
    assert U.HEADING_CONFIDENCE.from_sigma(math.radians(0.011)) == "prec0-0125deg"
    assert U.HEADING_CONFIDENCE.from_sigma(math.radians(0.005)) == "prec0-01deg"
    assert U.HEADING_CONFIDENCE.to_sigma("prec0-0125deg") == pytest.approx(math.radians(0.0125))


def test_confidence_tables_match_the_module_enumerations():
    for scale in (U.POSITION_CONFIDENCE, U.ELEVATION_CONFIDENCE, U.TIME_CONFIDENCE, U.SPEED_CONFIDENCE,
                  U.HEADING_CONFIDENCE, U.ACCELERATION_CONFIDENCE, U.YAW_RATE_CONFIDENCE,
                  U.SIZE_CONFIDENCE):
        assert len(scale.names) == len(scale.bounds) + 1, scale.type_name
    assert len(U.TIME_CONFIDENCE.names) == 40
    assert U.TIME_CONFIDENCE.to_sigma("time-000-000-000-000-01") == pytest.approx(1e-11)
    assert U.TIME_CONFIDENCE.from_sigma(0.004) == "time-000-005"


def test_confidence_round_trip_brackets_sigma():
    for scale in (U.POSITION_CONFIDENCE, U.SPEED_CONFIDENCE, U.SIZE_CONFIDENCE, U.TIME_CONFIDENCE):
        for sigma in [10.0 ** e for e in range(-10, 3)] + [0.37, 1.7, 42.0]:
            bound = scale.to_sigma(scale.from_sigma(sigma))
            if bound is None:
                assert sigma > max(scale.bounds)
                continue
            assert bound >= sigma
            assert all(b < sigma or b >= bound for b in scale.bounds)


def test_confidence_errors():
    with pytest.raises(V2XValueError, match="is negative"):
        U.SPEED_CONFIDENCE.from_sigma(-1.0)
    with pytest.raises(V2XValueError, match=r"^speedConfidence='fast' is not one of unavailable, prec100ms"):
        U.SPEED_CONFIDENCE.to_sigma("fast", "speedConfidence")
