"""The columns path (coopdrive.v2x.sdsm_columns, SdsmWriter.packer_from_world) writes
the same J2735 values, bits and frames as the scalar path (objects_from_world ->
object_to_j2735), and leaves every value it does not accept to the scalar path, whose
error names it."""

from __future__ import annotations

import numpy as np
import pytest

from coopdrive.v2x.errors import V2XValueError
from coopdrive.v2x.fastcheck import fast_bits
from coopdrive.v2x.geodesy import GeoOrigin
from coopdrive.v2x.messages import ObjectClass
from coopdrive.v2x.config import SdsmConfig
from coopdrive.v2x.sdsm_columns import objects_to_j2735
from coopdrive.v2x.writer import SdsmWriter

ORIGIN = GeoOrigin(31.2304, 121.4737, 4.0)


def tracks(rng: np.random.Generator, n: int) -> dict:
    """Seeded random world tracks of every class, with values on rounding half-steps."""
    heading = rng.uniform(-10.0, 10.0, n)
    heading[:4] = [0.0, -np.pi, np.pi, np.pi / 2]
    length = rng.uniform(0.3, 9.0, n).round(3)
    length[4:8] = [4.005, 4.015, 0.125, 2.255]  # half steps of 0.01 m (VehicleLength) in decimal
    return dict(
        ids=rng.integers(0, 65536, n), classes=rng.choice([int(c) for c in ObjectClass], n),
        position=np.c_[rng.uniform(-300, 300, (n, 2)), rng.uniform(-1, 3, n)],
        velocity=rng.normal(0.0, 8.0, (n, 2)), heading=heading.astype(np.float32),
        length=length.astype(np.float32), width=rng.uniform(0.3, 3.0, n).astype(np.float32),
        height=rng.uniform(0.5, 4.0, n).astype(np.float32), measured_s=10.0 - rng.uniform(0.0, 1.0, n),
        pos_sigma_m=rng.uniform(0.0, 3.0, n).astype(np.float32),
        speed_sigma_mps=rng.uniform(0.0, 2.0, n).astype(np.float32),
        heading_sigma_rad=rng.uniform(0.0, 0.3, n).astype(np.float32),
    )


def fast_only(writer: SdsmWriter, now_s: float, t: dict):
    """``writer.packer_from_world`` that fails if the columns path gave the tracks to the scalar path."""
    scalar = writer.objects_from_world
    writer.objects_from_world = None  # (an instance attribute: calling it would raise)
    try:
        return writer.packer_from_world(now_s, **t)
    finally:
        writer.objects_from_world = scalar


@pytest.mark.parametrize("content", ["minimal", "vehicle", "full"])
def test_columns_write_the_scalar_paths_values_bits_and_frames(content):
    writer = SdsmWriter(SdsmConfig(content=content), ORIGIN, (3.0, -4.0, 6.0), b"RSU0")
    for seed in range(5):
        t = tracks(np.random.default_rng(seed), 40)
        fast = fast_only(writer, 10.0, t)
        slow = writer.packer(10.0, writer.objects_from_world(10.0, **t))
        assert fast.values == slow.values
        assert fast.bits == slow.bits == [fast_bits("DetectedObjectData", v) for v in fast.values]
        assert fast.header_bits == slow.header_bits
        count = writer.msg_count
        frame = fast.pack(600).frame
        writer.msg_count = count
        assert frame == slow.pack(600).frame


def test_columns_with_scalar_and_absent_members_match():
    writer = SdsmWriter(SdsmConfig(content="vehicle"), ORIGIN, (0.0, 0.0, 5.0), b"RSU0")
    t = tracks(np.random.default_rng(7), 12)
    t.update(pos_sigma_m=0.3, speed_sigma_mps=None, heading_sigma_rad=None, measured_s=None,
             position=t["position"][:, :2], class_confidence=0.9)
    assert fast_only(writer, 10.0, t).values == writer.packer(
        10.0, writer.objects_from_world(10.0, **t)).values


@pytest.mark.parametrize("field, bad, where", [
    ("heading", np.nan, "objects[3].detObjCommon.heading=nan is not a finite number"),
    ("position", 1e5, "objects[3].detObjCommon.pos.offsetX"),
    ("length", 50.0, "objects[3].detObjOptData.detVeh.size.length"),
    ("pos_sigma_m", -1.0, "is negative"),
])
def test_a_value_the_columns_refuse_gets_the_scalar_paths_error(field, bad, where):
    writer = SdsmWriter(SdsmConfig(content="vehicle"), ORIGIN, (0.0, 0.0, 5.0), b"RSU0")
    t = tracks(np.random.default_rng(3), 8)
    t["classes"][:] = int(ObjectClass.VEHICLE)
    values = t[field].copy()
    values[3] = bad
    t[field] = values
    with pytest.raises(V2XValueError) as slow:
        writer.packer(10.0, writer.objects_from_world(10.0, **t))
    with pytest.raises(V2XValueError) as fast:
        writer.packer_from_world(10.0, **t)
    assert str(fast.value) == str(slow.value)
    assert where in str(fast.value)


def test_columns_refuse_an_unknown_class_and_a_bad_id():
    cols = dict(content="vehicle", east_m=[1.0], north_m=[2.0], up_m=None, speed_mps=[1.0], heading_rad=[0.0],
                length_m=[4.0], width_m=[2.0], height_m=[1.5], time_offset_s=[0.0])
    assert objects_to_j2735(object_id=np.array([5]), object_class=[99], **cols) is None
    assert objects_to_j2735(object_id=np.array([70000]), object_class=[0], **cols) is None
    ok = objects_to_j2735(object_id=np.array([5]), object_class=[0], **cols)
    assert ok[0]["detObjCommon"]["objectID"] == 5 and ok[0]["detObjCommon"]["pos"] == {"offsetX": 10, "offsetY": 20}
