"""Round trips of hypothesis-generated valid messages: exact at the J2735 integer level
(UPER and JSON), within half a quantisation step at the SI level."""

from __future__ import annotations

import math
from datetime import datetime, timedelta, timezone

from hypothesis import HealthCheck, given, settings, strategies as st

from coopdrive.v2x import codec, schema as S, units as U
from coopdrive.v2x.messages import (
    Acceleration4Way, Attitude, DetectedObject, ObjectClass, Sdsm, SdsmHeader,
)
from coopdrive.v2x.sdsm import decode_sdsm, encode_sdsm

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# --------------------------------------------------------------------------- J2735 values
def _bits(n: int):
    octets = (n + 7) // 8
    pad = 8 * octets - n
    return st.integers(0, 2 ** n - 1).map(lambda v: ((v << pad).to_bytes(octets, "big"), n))


def strategy(node: S._Node, max_items: int = 3):
    """Valid values of a schema node (extension roots only; lists kept short)."""
    if isinstance(node, S._Integer):
        return st.integers(node.lo, node.hi)
    if isinstance(node, S._Boolean):
        return st.booleans()
    if isinstance(node, S._Enumerated):
        return st.sampled_from(node.root)
    if isinstance(node, S._Octets):
        lo, hi = node.lo or 0, node.hi if node.hi is not None else 8
        hi = min(hi, lo + 8)
        if node.kind == "OCTET STRING":
            return st.binary(min_size=lo, max_size=hi)
        if node.kind == "IA5String":
            return st.text(alphabet=st.characters(max_codepoint=127), min_size=lo, max_size=hi)
        return st.integers(lo, hi).flatmap(_bits)
    if isinstance(node, S._SequenceOf):
        lo = node.lo or 0
        return st.lists(strategy(node.element, max_items), min_size=lo, max_size=max(lo, min(node.hi or lo + max_items, lo + max_items)))
    if isinstance(node, S._Choice):
        return st.one_of([strategy(n, max_items).map(lambda v, name=name: (name, v)) for name, n in node.members])
    if isinstance(node, S._Sequence):
        required = {name: strategy(n, max_items) for name, n, opt in node.members if not opt}
        optional = {name: strategy(n, max_items) for name, n, opt in node.members if opt}
        return st.fixed_dictionaries(required, optional=optional)
    raise TypeError(type(node).__name__)


def message_strategy(kind: str):
    return st.deferred(lambda: strategy(S.schema().node(codec.kind_of(kind).type_name), 2))


@SETTINGS
@given(message_strategy("sdsm"))
def test_sdsm_values_round_trip_exactly(value):
    frame = codec.encode("sdsm", value)
    assert codec.decode(frame) == ("sdsm", value)
    assert codec.from_json(codec.to_json("sdsm", value)) == ("sdsm", value)
    bits = codec.validate("sdsm", value)
    assert len(frame) == codec.frame_bytes(codec.payload_bytes_of(bits))


@SETTINGS
@given(message_strategy("bsm"))
def test_bsm_values_round_trip_exactly(value):
    frame = codec.encode("bsm", value)
    assert codec.decode(frame) == ("bsm", value)
    assert codec.from_json(codec.to_json("bsm", value)) == ("bsm", value)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(message_strategy("map"))
def test_map_values_round_trip_exactly(value):
    frame = codec.encode("map", value)
    assert codec.decode(frame) == ("map", value)
    assert codec.from_json(codec.to_json("map", value)) == ("map", value)


# --------------------------------------------------------------------------- SI values
def _opt(s):
    return st.none() | s


def _f(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


SIGMA = _opt(_f(0.0, 600.0))


@st.composite
def objects(draw, object_id: int):
    cls = draw(st.sampled_from(list(ObjectClass)))
    vehicle = cls == ObjectClass.VEHICLE
    max_size = (40.95, 10.23, 6.35) if vehicle else (102.3, 102.3, 102.3)
    sized = draw(st.booleans())
    return DetectedObject(
        object_id=object_id, object_class=cls,
        east_m=draw(_f(-3276.7, 3276.7)), north_m=draw(_f(-3276.7, 3276.7)),
        up_m=draw(_opt(_f(-3276.7, 3276.7))),
        speed_mps=draw(_opt(_f(0.0, 163.8))), heading_rad=draw(_opt(_f(-10.0, 10.0))),
        length_m=draw(_f(0.0, max_size[0])) if sized else None,
        width_m=draw(_f(0.0, max_size[1])) if sized else None,
        height_m=draw(_opt(_f(0.0, max_size[2]))),
        time_offset_s=draw(_f(-1.5, 1.5)), class_confidence=draw(_opt(_f(0.0, 1.0))),
        pos_sigma_m=draw(SIGMA), up_sigma_m=draw(SIGMA), speed_sigma_mps=draw(SIGMA),
        heading_sigma_rad=draw(_opt(_f(0.0, 0.2))), time_sigma_s=draw(SIGMA),
        length_sigma_m=draw(SIGMA), width_sigma_m=draw(SIGMA), height_sigma_m=draw(SIGMA),
        speed_up_mps=draw(_opt(_f(0.0, 163.8))), speed_up_sigma_mps=draw(SIGMA),
        accel=draw(_opt(st.builds(
            Acceleration4Way, long_mps2=_opt(_f(-20.0, 20.0)), lat_mps2=_opt(_f(-20.0, 20.0)),
            vert_mps2=_opt(_f(-24.0, 24.0)), yaw_rate_rps=_f(-5.7, 5.7),
            long_sigma_mps2=SIGMA, lat_sigma_mps2=SIGMA, vert_sigma_mps2=SIGMA,
            yaw_rate_sigma_rps=_opt(_f(0.0, 2.0))))),
        attitude=draw(_opt(st.builds(Attitude, _f(-1.57, 1.57), _f(-3.14, 3.14), _f(-3.14, 3.14)))) if vehicle else None,
        vehicle_class=draw(_opt(st.integers(0, 255))) if vehicle else None,
    )


@st.composite
def messages(draw):
    n = draw(st.integers(1, 6))
    objs = tuple(draw(objects(i)) for i in range(n))
    t = datetime(2024, 1, 1, tzinfo=timezone.utc) + timedelta(milliseconds=draw(st.integers(0, 10 ** 10)))
    header = SdsmHeader(
        msg_count=draw(st.integers(0, 127)), source_id=draw(st.binary(min_size=4, max_size=4)),
        time_utc=t, ref_lat_deg=draw(_f(-89.9, 89.9)), ref_lon_deg=draw(_f(-179.9, 179.9)),
        ref_alt_m=draw(_opt(_f(-409.5, 6143.9))), equipment_type=draw(st.sampled_from(["unknown", "rsu", "obu", "vru"])),
        semi_major_m=draw(_opt(_f(0.0, 12.7))), semi_minor_m=draw(_opt(_f(0.0, 12.7))),
        orientation_rad=draw(_opt(_f(-3.0, 3.0))), elevation_sigma_m=draw(_opt(_f(0.0, 400.0))),
        utc_offset_min=draw(_opt(st.integers(-840, 840))),
    )
    return Sdsm(header, objs)


def close(a, b, half_step, what):
    assert (a is None) == (b is None), what
    if a is not None:
        assert abs(a - b) <= half_step * (1 + 1e-9) + 1e-12, (what, a, b)


def bracket(sigma, back, scale, what):
    # the decoded bound is the smallest one not below sigma (None beyond the largest)
    if sigma is None or sigma > max(scale.bounds):
        assert back is None, what
    else:
        assert back is not None and back >= sigma, (what, sigma, back)


def angle_close(a, b, half_step, what):
    assert (a is None) == (b is None), what
    if a is not None:
        assert abs(U.wrap_angle(a - b)) <= half_step + 1e-12, (what, a, b)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(messages())
def test_si_round_trip_is_within_half_a_step(msg):
    back = decode_sdsm(encode_sdsm(msg, "full"))
    h, g = msg.header, back.header
    assert (g.msg_count, g.source_id, g.equipment_type, g.utc_offset_min) == (
        h.msg_count, h.source_id, h.equipment_type, h.utc_offset_min)
    assert g.time_utc == h.time_utc
    close(g.ref_lat_deg, h.ref_lat_deg, 0.5e-7, "lat")
    close(g.ref_lon_deg, h.ref_lon_deg, 0.5e-7, "lon")
    close(g.ref_alt_m, h.ref_alt_m, 0.05, "alt")
    close(g.semi_major_m, h.semi_major_m, 0.025, "semiMajor")
    angle_close(g.orientation_rad, h.orientation_rad, math.radians(180 / 65535), "orientation")
    bracket(h.elevation_sigma_m, g.elevation_sigma_m, U.ELEVATION_CONFIDENCE, "refPosElConf")
    deg = math.radians
    for o, b in zip(msg.objects, back.objects):
        assert b.object_id == o.object_id and b.object_class == o.object_class
        close(b.east_m, o.east_m, 0.05, "east")
        close(b.north_m, o.north_m, 0.05, "north")
        close(b.up_m, o.up_m, 0.05, "up")
        close(b.speed_mps, o.speed_mps, 0.01, "speed")
        angle_close(b.heading_rad, o.heading_rad, deg(0.0125 / 2), "heading")
        close(b.time_offset_s, o.time_offset_s, 0.0005, "time")
        close(b.class_confidence or 0.0, o.class_confidence or 0.0, 0.005, "class confidence")
        bracket(o.pos_sigma_m, b.pos_sigma_m, U.POSITION_CONFIDENCE, "pos sigma")
        bracket(o.speed_sigma_mps, b.speed_sigma_mps, U.SPEED_CONFIDENCE, "speed sigma")
        bracket(o.time_sigma_s, b.time_sigma_s, U.TIME_CONFIDENCE, "time sigma")
        close(b.speed_up_mps, o.speed_up_mps, 0.01, "speedZ")
        vru = o.object_class in (ObjectClass.PEDESTRIAN, ObjectClass.CYCLIST)
        sized = o.length_m is not None and not vru
        step = {ObjectClass.VEHICLE: (0.005, 0.005, 0.025)}.get(o.object_class, (0.05, 0.05, 0.05))
        close(b.length_m, o.length_m if sized else None, step[0], "length")
        close(b.width_m, o.width_m if sized else None, step[1], "width")
        height_sent = not vru and (o.height_m is not None) and (sized or o.object_class == ObjectClass.VEHICLE)
        close(b.height_m, o.height_m if height_sent else None, step[2], "height")
        if sized:
            bracket(o.length_sigma_m, b.length_sigma_m, U.SIZE_CONFIDENCE, "length sigma")
        if o.accel is not None:
            a, c = o.accel, b.accel
            close(c.long_mps2, a.long_mps2, 0.005, "accel long")
            close(c.lat_mps2, a.lat_mps2, 0.005, "accel lat")
            close(c.vert_mps2, a.vert_mps2, 0.01 * U.STANDARD_GRAVITY, "accel vert")
            close(c.yaw_rate_rps, a.yaw_rate_rps, deg(0.005), "yaw rate")
        else:
            assert b.accel is None
        if o.attitude is not None:
            for name in ("pitch_rad", "roll_rad", "yaw_rad"):
                close(getattr(b.attitude, name), getattr(o.attitude, name), deg(0.0125 / 2), name)
        if o.object_class == ObjectClass.VEHICLE and o.vehicle_class is not None:
            assert b.vehicle_class == o.vehicle_class


@settings(max_examples=40, deadline=None)
@given(messages())
def test_si_to_j2735_is_idempotent(msg):
    # decode(encode(x)) is a fixed point: encoding it again gives the same bytes
    frame = encode_sdsm(msg, "full")
    assert encode_sdsm(decode_sdsm(frame), "full") == frame


def test_256_objects_round_trip():
    value = {"msgCnt": 1, "sourceID": b"ABCD", "equipmentType": "rsu", "sDSMTimeStamp": {},
             "refPos": {"lat": 0, "long": 0}, "refPosXYConf": {"semiMajor": 0, "semiMinor": 0, "orientation": 0},
             "objects": [{"detObjCommon": {
                 "objType": "vehicle", "objTypeCfd": 1, "objectID": i, "measurementTime": 0,
                 "timeConfidence": "unavailable", "pos": {"offsetX": i, "offsetY": -i},
                 "posConfidence": {"pos": "a1m", "elevation": "unavailable"}, "speed": i,
                 "speedConfidence": "prec1ms", "heading": i, "headingConf": "prec01deg"}} for i in range(256)]}
    frame = codec.encode("sdsm", value)
    assert codec.decode(frame) == ("sdsm", value)
