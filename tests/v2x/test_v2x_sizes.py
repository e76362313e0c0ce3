"""UPER sizes from hand-computed bit counts (X.691 unaligned PER)."""

from __future__ import annotations

import pytest

from coopdrive.v2x import codec
from coopdrive.v2x.bsm import encode_bsm
from coopdrive.v2x.messages import DetectedObject, ObjectClass
from coopdrive.v2x.samples import sample_bsm, sample_object, sample_sdsm
from coopdrive.v2x.schema import schema
from coopdrive.v2x.sdsm import encode_sdsm, object_to_j2735, sdsm_to_j2735

# DetectedObjectData with only mandatory members:
#   1 (detObjOptData present?) + DetectedObjectCommonData: 1 (extension bit) + 7 (optional
#   bits) + objType 3 (ext bit + 2) + objTypeCfd 7 (0..101) + objectID 16 + measurementTime
#   12 (-1500..1500) + timeConfidence 6 (40 values) + pos 33 (1 + 2 x 16) + posConfidence 8
#   + speed 13 + speedConfidence 3 + heading 15 (0..28800) + headingConf 3
MANDATORY_OBJECT_BITS = 1 + 1 + 7 + 3 + 7 + 16 + 12 + 6 + 33 + 8 + 13 + 3 + 15 + 3
# Header as the writer sends it: 1 (refPosElConf present?) + msgCnt 7 + sourceID 32 +
#   equipmentType 3 + DDateTime 7 + year 12 + month 4 + day 5 + hour 5 + minute 6 +
#   second 16 + Position3D (1 + 2 + lat 31 + long 32 + elevation 16) + PositionalAccuracy
#   32 + refPosElConf 4 + list length 8 (SIZE(1..256))
HEADER_BITS = 1 + 7 + 32 + 3 + 7 + 12 + 4 + 5 + 5 + 6 + 16 + (1 + 2 + 31 + 32 + 16) + 32 + 4 + 8
OFFSET_Z_BITS = 16
# detVeh {size, height, vehicleSizeConfidence{width, length, height}}: choice index 2 +
#   extension bit 1 + 10 optional bits + VehicleSize (10 + 12) + VehicleHeight 7 +
#   confidence (1 + 3 x 4)
DET_VEH_BITS = 2 + 1 + 10 + 22 + 7 + 13
# full: accel4way (12 + 12 + 8 + 16) + 4 confidences x 3 + vehAttitude (14 + 15 + 15) +
#   vehicleClass 8 + classConf 7
FULL_EXTRA_BITS = 48 + 12 + 44 + 8 + 7


def test_hand_counts():
    assert MANDATORY_OBJECT_BITS == 128
    assert HEADER_BITS == 224


def object_bits(obj: DetectedObject, content: str) -> int:
    return schema().node("DetectedObjectData").check(object_to_j2735(obj, content), "")


def test_mandatory_object_is_exactly_128_bits():
    assert object_bits(sample_object(0), "minimal") == MANDATORY_OBJECT_BITS


@pytest.mark.parametrize("cls, content, bits", [
    (ObjectClass.VEHICLE, "vehicle", 128 + OFFSET_Z_BITS + DET_VEH_BITS),  # 199
    (ObjectClass.VEHICLE, "full", 128 + OFFSET_Z_BITS + DET_VEH_BITS + FULL_EXTRA_BITS),  # 318
    # detVRU {basicType}: index 2 + 4 optional bits + extensible enum 1 + 3
    (ObjectClass.PEDESTRIAN, "vehicle", 128 + 16 + 2 + 4 + 4),
    (ObjectClass.CYCLIST, "vehicle", 128 + 16 + 2 + 4 + 4),
    # detObst {obstSize{w, l, h}, confidence{w, l, h}}: index 2 + (1 + 3 x 10) + (1 + 3 x 4)
    (ObjectClass.ANIMAL, "vehicle", 128 + 16 + 2 + 31 + 13),
    (ObjectClass.UNKNOWN, "vehicle", 128 + 16 + 2 + 31 + 13),
    # a VRU at full gains accel4way + confidences only
    (ObjectClass.PEDESTRIAN, "full", 128 + 16 + 2 + 4 + 4 + 48 + 12),
])
def test_object_bits_per_class_and_content(cls, content, bits):
    assert object_bits(sample_object(3, cls), content) == bits


@pytest.mark.parametrize("content, per_object", [("minimal", 128), ("vehicle", 199), ("full", 318)])
def test_16_object_sdsm_frame_bytes(content, per_object):
    payload_bits = HEADER_BITS + 16 * per_object
    payload = (payload_bits + 7) // 8
    frame = encode_sdsm(sample_sdsm(16), content)
    assert len(frame) == 2 + 2 + payload  # [ext + messageId] + 2-byte length (>= 128 B)
    assert len(codec.unwrap(frame)[1]) == payload


def test_16_mandatory_objects_measure_288_bytes():
    # 224 + 16 x 128 = 2272 bits = 284 bytes of payload; the MessageFrame adds 4
    assert len(encode_sdsm(sample_sdsm(16), "minimal")) == 288


def test_frame_overhead_is_3_bytes_below_128_and_4_from_128():
    one = encode_sdsm(sample_sdsm(1), "minimal")
    assert len(one) == 3 + (HEADER_BITS + 128 + 7) // 8 == 47
    assert codec.frame_bytes(127) == 130 and codec.frame_bytes(128) == 132
    assert len(codec.wrap("sdsm", bytes(127))) == 130
    assert len(codec.wrap("sdsm", bytes(128))) == 132


def test_schema_bit_count_equals_encoder_for_every_level_and_mix():
    for mix in ("vehicles", "mixed"):
        for n in (1, 5, 16, 40):
            for content in ("minimal", "vehicle", "full"):
                value = sdsm_to_j2735(sample_sdsm(n, mix), content)
                bits = codec.validate("sdsm", value)
                assert (bits + 7) // 8 == len(codec.encode_payload("sdsm", value))


def test_bsm_core_is_37_bytes_and_40_framed():
    # 1 + 2 optional bits + BSMcoreData: msgCnt 7 + id 32 + secMark 16 + lat 31 + long 32 +
    # elev 16 + accuracy 32 + transmission 3 + speed 13 + heading 15 + angle 8 + accelSet 48
    # + brakes (5 + 2 + 2 + 2 + 2 + 2) + size 22 = 293 bits
    bits = 3 + 7 + 32 + 16 + 31 + 32 + 16 + 32 + 3 + 13 + 15 + 8 + 48 + 15 + 22
    assert bits == 293
    frame = encode_bsm(sample_bsm())
    assert len(codec.unwrap(frame)[1]) == 37 and len(frame) == 40


def test_header_without_optional_members_is_smallest():
    # without elevation (16), refPosElConf (4) and every DDateTime member (48 bits)
    value = sdsm_to_j2735(sample_sdsm(1), "minimal")
    del value["refPos"]["elevation"], value["refPosElConf"]
    value["sDSMTimeStamp"] = {}
    bits = codec.validate("sdsm", value)
    assert bits == HEADER_BITS - 16 - 4 - (12 + 4 + 5 + 5 + 6 + 16) + 128
