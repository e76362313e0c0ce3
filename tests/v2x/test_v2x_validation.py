"""Values out of range, of the wrong type, missing or unknown: each is a V2XError that
names the field path, before encoding and after decoding (UPER is not self-describing)."""

from __future__ import annotations

import copy
import re

import asn1tools
import pytest

from coopdrive.v2x import codec
from coopdrive.v2x.errors import V2XDecodeError, V2XError, V2XValueError
from coopdrive.v2x.messages import DetectedObject, ObjectClass
from coopdrive.v2x.samples import sample_sdsm
from coopdrive.v2x.schema import module_paths, schema
from coopdrive.v2x.sdsm import Sdsm, encode_sdsm, sdsm_to_j2735


@pytest.fixture()
def value():
    return sdsm_to_j2735(sample_sdsm(4), "vehicle")


def raises(v, message: str, kind: str = "sdsm"):
    with pytest.raises(V2XValueError, match="^" + re.escape(message) + "$") as info:
        codec.encode(kind, v)
    return info.value


def test_out_of_range_integer_names_the_path(value):
    value["objects"][3]["detObjCommon"]["speed"] = 9000
    e = raises(value, "objects[3].detObjCommon.speed: expected an integer between 0 and 8191, but got 9000")
    assert e.path == "objects[3].detObjCommon.speed"


def test_ranges_are_checked_by_asn1tools_and_types_by_the_schema(value):
    # the schema's walk counts bits and checks types; the range is asn1tools' check
    value["objects"][2]["detObjOptData"][1]["height"] = 900
    assert isinstance(schema().check("SensorDataSharingMessage", value), int)
    e = raises(value, "objects[2].detObjOptData.detVeh.height: expected an integer between 0 and 127, but got 900")
    assert e.path == "objects[2].detObjOptData.detVeh.height"
    value["objects"][2]["detObjOptData"][1]["height"] = True  # an int to asn1tools, not to the schema
    raises(value, "objects[2].detObjOptData.detVeh.height: expected an integer, got bool True")


def test_list_sizes(value):
    value["objects"] = value["objects"] * 75  # 300
    raises(value, "objects: expected a list of between 1 and 256 elements, but got 300")
    value["objects"] = []
    raises(value, "objects: expected a list of between 1 and 256 elements, but got 0")


def test_wrong_types(value):
    v = copy.deepcopy(value)
    v["objects"][0]["detObjCommon"]["speed"] = "fast"
    raises(v, "objects[0].detObjCommon.speed: expected an integer, got str 'fast'")
    v = copy.deepcopy(value)
    v["objects"][0]["detObjCommon"]["speed"] = True
    raises(v, "objects[0].detObjCommon.speed: expected an integer, got bool True")
    v = copy.deepcopy(value)
    v["sourceID"] = "RSU1"
    raises(v, "sourceID: expected bytes, got str 'RSU1'")
    v = copy.deepcopy(value)
    v["objects"] = {"a": 1}
    raises(v, "objects: expected a list, got dict")
    raises([1, 2], "SensorDataSharingMessage: expected a mapping of members, got list")


def test_sizes_of_strings(value):
    value["sourceID"] = b"RSU"
    raises(value, "sourceID: expected between 4 and 4 bytes, but got 3")


def test_missing_and_unknown_members(value):
    v = copy.deepcopy(value)
    del v["objects"][0]["detObjCommon"]["speed"]
    raises(v, "objects[0].detObjCommon: missing member 'speed'")
    v = copy.deepcopy(value)
    v["objects"][1]["detObjCommon"]["spede"] = 1
    with pytest.raises(V2XValueError, match=r"^objects\[1\]\.detObjCommon: unknown member 'spede'; allowed: "):
        codec.encode("sdsm", v)


def test_enumerations_and_choices(value):
    v = copy.deepcopy(value)
    v["equipmentType"] = "car"
    raises(v, "equipmentType='car' is not one of unknown, rsu, obu, vru")
    v = copy.deepcopy(value)
    v["objects"][0]["detObjOptData"] = ("detCar", {})
    raises(v, "objects[0].detObjOptData: alternative 'detCar' is not one of detVeh, detVRU, detObst")
    v = copy.deepcopy(value)
    v["objects"][0]["detObjOptData"] = {"detVeh": {}}
    raises(v, "objects[0].detObjOptData: expected a (alternative, value) pair, got {'detVeh': {}}")


def test_unknown_kind():
    with pytest.raises(V2XValueError, match=r"^message kind 'cam' is not one of sdsm, bsm, map$"):
        codec.encode("cam", {})


def test_si_values_out_of_range_name_the_field():
    msg = sample_sdsm(2)
    far = DetectedObject(7, ObjectClass.VEHICLE, east_m=5000.0, north_m=0.0)
    with pytest.raises(V2XValueError, match=r"^objects\[1\]\.detObjCommon\.pos\.offsetX=5000 m out of "):
        encode_sdsm(Sdsm(msg.header, (msg.objects[0], far)), "minimal")
    bad_id = DetectedObject(70000, ObjectClass.VEHICLE, east_m=1.0, north_m=0.0)
    with pytest.raises(V2XValueError, match=r"^objects\[0\]\.detObjCommon\.objectID=70000 out of 0\.\.65535$"):
        encode_sdsm(Sdsm(msg.header, (bad_id,)), "minimal")
    with pytest.raises(V2XValueError, match=r"^content='max' is not one of minimal, vehicle, full$"):
        encode_sdsm(msg, "max")


def test_all_errors_are_value_errors():
    assert issubclass(V2XValueError, V2XError) and issubclass(V2XDecodeError, V2XError)
    assert issubclass(V2XError, ValueError)


# --------------------------------------------------------------------------- decode side
def _variant(replace_from: str, replace_to: str) -> asn1tools.compiler.Specification:
    """The project's modules with one definition changed (same bits, other range)."""
    texts = {p.name: p.read_text() for p in module_paths()}
    joined = "\n".join(texts.values())
    assert replace_from in joined
    return asn1tools.compile_string(joined.replace(replace_from, replace_to), "uper")


def test_decoded_values_are_range_checked(value):
    # Heading takes 15 bits; a stack with another range can write 30000, which UPER decodes
    wide = _variant("Heading ::= INTEGER (0..28800)", "Heading ::= INTEGER (0..32767)")
    value["objects"][2]["detObjCommon"]["heading"] = 30000
    payload = wide.encode("SensorDataSharingMessage", value)
    frame = codec.wrap("sdsm", payload)
    with pytest.raises(V2XDecodeError, match=re.escape(
            "SDSM: decoded value is invalid: objects[2].detObjCommon.heading: "
            "expected an integer between 0 and 28800, but got 30000")):
        codec.decode(frame)


def test_unknown_extension_values_are_rejected(value):
    newer = _variant("vru (3), ... }", "vru (3), ..., drone (4) }")
    value["equipmentType"] = "drone"
    frame = codec.wrap("sdsm", newer.encode("SensorDataSharingMessage", value))
    with pytest.raises(V2XDecodeError, match=re.escape(
            "SDSM: decoded value is invalid: equipmentType: unknown extension value")):
        codec.decode(frame)


def test_a_wrapped_list_length_is_caught_by_the_size_check(value):
    # asn1tools without checks writes 300 items with a wrapped 8-bit length (44): the bytes
    # left over after 44 objects betray it
    value["objects"] = value["objects"] * 75
    payload = codec.uper().encode("SensorDataSharingMessage", value)
    with pytest.raises(V2XDecodeError, match=r"^SDSM: the payload has \d+ bytes but its content takes \d+"):
        codec.decode(codec.wrap("sdsm", payload))


def test_wrong_message_id_and_trailing_bytes(sdsm_vectors, map_vector):
    with pytest.raises(V2XDecodeError, match=r"^messageId=18 carries a MAP, expected a SDSM \(41\)$"):
        codec.decode(map_vector, "sdsm")
    with pytest.raises(V2XDecodeError, match=r"^MessageFrame: 61 bytes but the frame declares a 57-byte payload"):
        codec.decode(sdsm_vectors[0] + b"\x00")
    unknown = bytes([0x00, 0x63]) + sdsm_vectors[0][2:]
    with pytest.raises(V2XDecodeError, match=r"^messageId=99 is not one of 41 \(SDSM\), 20 \(BSM\), 18 \(MAP\)$"):
        codec.decode(unknown)


def test_json_input_is_validated(sdsm_vectors):
    kind, value = codec.decode(sdsm_vectors[0])
    text = codec.to_json(kind, value).replace('"speed":2100', '"speed":9000')
    with pytest.raises(V2XDecodeError, match=re.escape("SDSM: objects[0].detObjCommon.speed: expected an integer between 0 and 8191, but got 9000")):
        codec.from_json(text)
    with pytest.raises(V2XDecodeError, match=r"^JSON: not valid JSON"):
        codec.from_json("{")
    with pytest.raises(V2XDecodeError, match=r"^SDSM: msgCnt: expected an integer, got str 'x'$"):
        codec.from_json('{"messageId": 41, "value": {"msgCnt": "x"}}')
    with pytest.raises(V2XDecodeError, match=r"^SDSM: JSON does not match SensorDataSharingMessage \("):
        codec.from_json('{"messageId": 41, "value": {"sourceID": "zz"}}')
    with pytest.raises(V2XDecodeError, match=r"^messageId=True is not one of 41 \(SDSM\)"):
        codec.from_json('{"messageId": true, "value": {}}')
