"""BSM core data: SI <-> J2735 with the SAE J670 sign conventions."""

from __future__ import annotations

import math

import pytest

from coopdrive.v2x.bsm import bsm_to_j2735, decode_bsm, encode_bsm
from coopdrive.v2x.samples import sample_bsm


def test_round_trip_and_conventions():
    b = sample_bsm()
    v = bsm_to_j2735(b)["coreData"]
    assert v["heading"] == 28400  # 95 deg CCW from east = 355 deg from north, / 0.0125
    assert v["angle"] == 2  # 3 deg to the right = +2 x 1.5 deg in J2735
    assert v["accelSet"]["lat"] == -10  # 0.1 m/s^2 to the left is -0.1 in J2735 (positive right)
    assert v["accelSet"]["yaw"] == round(-math.degrees(0.02) / 0.01)
    assert v["brakes"]["wheelBrakes"] == (b"\x00", 5)
    back = decode_bsm(encode_bsm(b))
    assert back.heading_rad == pytest.approx(math.radians(95.0))
    assert back.steering_rad == pytest.approx(math.radians(-3.0))
    assert back.accel.lat_mps2 == pytest.approx(0.1)
    assert (back.lat_deg, back.lon_deg) == pytest.approx((b.lat_deg, b.lon_deg), abs=0.5e-7)
    assert back.wheel_brakes == (False, False, False, False)
    assert (back.transmission, back.scs) == ("forwardGears", "on")


def test_unavailable_values():
    b = sample_bsm().__class__(msg_count=0, temp_id=b"\x00\x00\x00\x01", sec_mark_s=None, lat_deg=None,
                               lon_deg=None, elev_m=None, speed_mps=None, heading_rad=None,
                               length_m=4.0, width_m=1.8)
    v = bsm_to_j2735(b)["coreData"]
    assert (v["secMark"], v["lat"], v["long"], v["elev"], v["speed"], v["heading"], v["angle"]) == (
        65535, 900000001, 1800000001, -4096, 8191, 28800, 127)
    assert v["brakes"]["wheelBrakes"] == (b"\x80", 5)
    back = decode_bsm(encode_bsm(b))
    assert (back.lat_deg, back.speed_mps, back.heading_rad, back.wheel_brakes) == (None, None, None, None)
