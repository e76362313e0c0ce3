"""13-dim object tokens in the receiver frame from decoded SDSMs."""

from __future__ import annotations

import math
from datetime import timedelta

import numpy as np
import pytest

from coopdrive.v2x.config import SdsmConfig, TokenConfig
from coopdrive.v2x.geodesy import GeoOrigin, Pose
from coopdrive.v2x.messages import DetectedObject, ObjectClass, Sdsm
from coopdrive.v2x.sdsm import decode_sdsm
from coopdrive.v2x.writer import SdsmWriter
from coopdrive.v2x.tokens import CLASS_DEFAULT_SIZE, TOKEN_DIM, TOKEN_FEATURES, TokenFeature, object_tokens

ORIGIN = GeoOrigin(48.137, 11.575, 520.0)
RSU_AT = (20.0, -15.0, 6.0)


def make(objs_world, now_s=10.0, content="vehicle", **kw):
    """An SDSM decoded from the wire, for objects given in world coordinates."""
    w = SdsmWriter(SdsmConfig(content=content), ORIGIN, RSU_AT, b"RSU7")
    objs = []
    for i, spec in enumerate(objs_world):
        spec = dict(spec)
        x, y = spec.pop("xy")
        e, n, u = w.offsets(x, y, spec.pop("z", 0.0))
        objs.append(DetectedObject(object_id=i, east_m=float(e), north_m=float(n), up_m=float(u), **spec))
    frame = w.packer(now_s, objs).pack(1e9).frame
    return decode_sdsm(frame), w.epoch


def test_feature_order():
    assert TOKEN_FEATURES == ("x", "y", "z", "l", "w", "h", "sin", "cos", "vx", "vy", "c_veh", "c_ped", "c_cyc")
    assert TOKEN_DIM == len(TOKEN_FEATURES) == 13 and [int(f) for f in TokenFeature] == list(range(TOKEN_DIM))
    assert (TokenFeature.SIN_HEADING, TokenFeature.IS_VEHICLE) == (TOKEN_FEATURES.index("sin"), TOKEN_FEATURES.index("c_veh"))


def test_tokens_in_the_ego_frame():
    msg, epoch = make([
        dict(xy=(110.0, 50.0), object_class=ObjectClass.VEHICLE, speed_mps=10.0, heading_rad=math.pi / 2,
             length_m=4.8, width_m=2.0, height_m=1.6),
        dict(xy=(100.0, 60.0), object_class=ObjectClass.CYCLIST, speed_mps=4.0, heading_rad=0.0),
    ])
    # ego at (100, 50) heading north: forward = north, left = west
    ego = Pose(100.0, 50.0, math.pi / 2)
    t = object_tokens([msg], ego, ORIGIN, 10.0, TokenConfig(max_tokens=4, extrapolate=False), epoch)
    assert t.tokens.shape == (4, 13) and t.tokens.dtype == np.float32
    assert t.mask.tolist() == [True, True, False, False]
    cyc, veh = t.tokens[0], t.tokens[1]  # nearest first: cyclist 10 m ahead, car 10 m right
    np.testing.assert_allclose(cyc[:3], (10.0, 0.0, 0.0), atol=0.06)
    np.testing.assert_allclose(cyc[3:6], CLASS_DEFAULT_SIZE[ObjectClass.CYCLIST], atol=1e-6)  # no sizes sent
    np.testing.assert_allclose(cyc[6:8], (math.sin(-math.pi / 2), math.cos(-math.pi / 2)), atol=1e-4)
    np.testing.assert_allclose(cyc[8:10], (0.0, -4.0), atol=1e-3)  # moving east = to the ego's right
    assert cyc[10:].tolist() == [0.0, 0.0, 1.0]
    np.testing.assert_allclose(veh[:6], (0.0, -10.0, 0.0, 4.8, 2.0, 1.6), atol=0.06)
    np.testing.assert_allclose(veh[6:10], (0.0, 1.0, 10.0, 0.0), atol=1e-3)
    assert veh[10:].tolist() == [1.0, 0.0, 0.0]
    assert not t.tokens[2:].any()
    assert t.keys == ((b"RSU7", 1), (b"RSU7", 0))


def test_extrapolation_by_message_age():
    msg, epoch = make([dict(xy=(100.0, 0.0), object_class=ObjectClass.VEHICLE, speed_mps=10.0,
                            heading_rad=0.0, time_offset_s=-0.2)], now_s=10.0)
    ego = Pose(0.0, 0.0, 0.0)
    # measured at 9.8 s; received at 10.3 s: 0.5 s old -> 5 m further east
    moved = object_tokens([msg], ego, ORIGIN, 10.3, TokenConfig(), epoch).tokens[0]
    still = object_tokens([msg], ego, ORIGIN, 10.3, TokenConfig(extrapolate=False), epoch).tokens[0]
    assert moved[0] - still[0] == pytest.approx(5.0, abs=1e-3)
    assert not object_tokens([msg], ego, ORIGIN, 11.4, TokenConfig(max_age_s=1.5), epoch).mask.any()


def test_noisy_ego_pose_shifts_the_tokens():
    msg, epoch = make([dict(xy=(50.0, 0.0), object_class=ObjectClass.PEDESTRIAN)])
    true = object_tokens([msg], Pose(0.0, 0.0, 0.0), ORIGIN, 10.0, TokenConfig(), epoch).tokens[0]
    noisy = object_tokens([msg], Pose(1.0, -0.5, math.radians(2.0)), ORIGIN, 10.0, TokenConfig(), epoch).tokens[0]
    c, s = math.cos(math.radians(2.0)), math.sin(math.radians(2.0))
    dx, dy = true[0] - 1.0, true[1] + 0.5
    np.testing.assert_allclose(noisy[:2], (c * dx + s * dy, -s * dx + c * dy), atol=1e-5)
    assert noisy[11] == 1.0  # pedestrian


def test_budget_keeps_the_nearest_and_dedupes_by_sender_and_id():
    specs = [dict(xy=(10.0 * (i + 1), 0.0), object_class=ObjectClass.VEHICLE) for i in range(6)]
    old, epoch = make(specs, now_s=10.0)
    new, _ = make(specs, now_s=10.5)
    t = object_tokens([old, new], Pose(0.0, 0.0, 0.0), ORIGIN, 10.5, TokenConfig(max_tokens=3), epoch)
    assert t.mask.tolist() == [True, True, True]
    assert [k[1] for k in t.keys] == [0, 1, 2]
    np.testing.assert_allclose(t.tokens[:, 0], (10.0, 20.0, 30.0), atol=0.06)
    far = object_tokens([old], Pose(0.0, 0.0, 0.0), ORIGIN, 10.0, TokenConfig(max_range_m=35.0), epoch)
    assert far.mask.sum() == 3


def test_missing_time_stamp_means_age_zero():
    msg, epoch = make([dict(xy=(10.0, 0.0), object_class=ObjectClass.VEHICLE, speed_mps=5.0, heading_rad=0.0)])
    untimed = Sdsm(msg.header.__class__(**{**msg.header.__dict__, "time_utc": None}), msg.objects)
    t = object_tokens([untimed], Pose(0.0, 0.0, 0.0), ORIGIN, 99.0, TokenConfig(), epoch)
    assert t.mask[0] and t.tokens[0, 0] == pytest.approx(10.0, abs=0.06)
    assert epoch + timedelta(seconds=10.0) == msg.header.time_utc
