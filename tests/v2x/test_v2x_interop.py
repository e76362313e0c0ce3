"""Real asn1c encodings (US DOT V2X-Hub test vectors) decode here and re-encode to the
identical bytes: the project's modules give the bits of SAE's official ones."""

from __future__ import annotations

import math

import pytest

from coopdrive.v2x import codec
from coopdrive.v2x.mapdata import decode_map
from coopdrive.v2x.sdsm import decode_sdsm, encode_sdsm

INDICES = range(6)


def test_six_sdsm_vectors_and_expectations_are_present(sdsm_vectors, sdsm_expected):
    assert len(sdsm_vectors) == 6
    assert [bytes.fromhex(e["hex"]) for e in sdsm_expected] == sdsm_vectors


@pytest.mark.parametrize("i", INDICES)
def test_sdsm_vector_decodes_to_the_expected_fields(i, sdsm_vectors, sdsm_expected):
    exp = sdsm_expected[i]
    frame = sdsm_vectors[i]
    assert len(frame) == exp["frame_bytes"]
    kind, payload = codec.unwrap(frame)
    assert kind.name == "sdsm" and kind.message_id == 41
    assert len(payload) == exp["payload_bytes"]
    _, v = codec.decode(frame, "sdsm")
    assert v["msgCnt"] == exp["msgCnt"]
    assert v["equipmentType"] == exp["equipmentType"]
    assert (v["refPos"]["lat"], v["refPos"]["long"]) == (exp["lat"], exp["long"])
    assert len(v["objects"]) == len(exp["objects"])
    for got, want in zip(v["objects"], exp["objects"]):
        c = got["detObjCommon"]
        assert c["objectID"] == want["objectID"]
        assert c["objType"] == want["objType"]
        assert (c["pos"]["offsetX"], c["pos"]["offsetY"]) == (want["offsetX"], want["offsetY"])
        assert c["speed"] == want["speed"]
        assert c["heading"] == want["heading"]
        assert got.get("detObjOptData", (None, None))[0] == want["opt"]


@pytest.mark.parametrize("i", INDICES)
def test_sdsm_vector_reencodes_to_identical_bytes(i, sdsm_vectors):
    kind, value = codec.decode(sdsm_vectors[i])
    assert codec.encode(kind, value) == sdsm_vectors[i]


@pytest.mark.parametrize("i", INDICES)
def test_sdsm_vector_json_round_trip_is_exact(i, sdsm_vectors):
    kind, value = codec.decode(sdsm_vectors[i])
    text = codec.to_json(kind, value)
    assert text.startswith('{"messageId":41,"value":{"msgCnt":')
    assert codec.from_json(text) == (kind, value)
    assert codec.encode(*codec.from_json(text)) == sdsm_vectors[i]


def test_sdsm_vector_bit_counts_match_the_payload(sdsm_vectors):
    # the schema's UPER bit count of each decoded value fills the payload to the octet
    for frame in sdsm_vectors:
        _, payload = codec.unwrap(frame)
        _, value = codec.decode(frame)
        bits = codec.validate("sdsm", value)
        assert (bits + 7) // 8 == len(payload)


def test_first_sdsm_vector_in_si_units(sdsm_vectors):
    msg = decode_sdsm(sdsm_vectors[0])
    h, o = msg.header, msg.objects[0]
    assert h.source_id == b"1234" and h.msg_count == 1
    assert (h.ref_lat_deg, h.ref_lon_deg, h.ref_alt_m) == pytest.approx((40.0, 60.0, 3.0))
    assert h.utc_offset_min == 400
    # DDateTime 2007-07-04 19:15 + 5000 ms, local time 400 min ahead of UTC
    assert h.time_utc.isoformat() == "2007-07-04T12:35:05+00:00"
    assert (o.east_m, o.north_m, o.up_m) == pytest.approx((400.0, -72.0, 2.0))
    assert o.speed_mps == pytest.approx(42.0)  # 2100 x 0.02 m/s
    assert o.heading_rad == pytest.approx(math.radians(-110.0))  # 200 deg from north, CW
    assert o.time_offset_s == pytest.approx(-1.1)
    assert o.object_class.name == "VEHICLE"
    # an SI message with every member modelled re-encodes to the vector's bytes
    assert encode_sdsm(msg, "full") == sdsm_vectors[0]


def test_obstacle_and_vru_vectors_in_si_units(sdsm_vectors):
    three = decode_sdsm(sdsm_vectors[5]).objects
    assert [o.object_class.name for o in three] == ["UNKNOWN", "PEDESTRIAN", "VEHICLE"]
    assert (three[0].width_m, three[0].length_m, three[0].height_m) == pytest.approx((0.5, 2.0, 1.0))
    assert (three[2].width_m, three[2].length_m, three[2].height_m) == pytest.approx((0.5, 0.5, 2.0))


def test_map_vector_decodes_and_reencodes_identically(map_vector):
    assert len(map_vector) == 549
    kind, value = codec.decode(map_vector)
    assert kind == "map"
    assert codec.encode(kind, value) == map_vector
    assert codec.from_json(codec.to_json(kind, value)) == (kind, value)
    (inter,) = value["intersections"]
    assert len(inter["laneSet"]) == 16
    assert inter["speedLimits"] == [{"type": "vehicleMaxSpeed", "speed": 1118},
                                    {"type": "vehicleMinSpeed", "speed": 0}]
    nodes = [len(l["nodeList"][1]) for l in inter["laneSet"]]
    assert set(nodes) == {2, 3}
    conns = [len(l.get("connectsTo", [])) for l in inter["laneSet"]]
    assert max(conns) == 2 and sum(conns) == 16


def test_map_vector_in_si_units(map_vector):
    m = decode_map(map_vector)
    (inter,) = m.intersections
    assert inter.intersection_id == 36243 and inter.revision == 113
    assert inter.lane_width_m == pytest.approx(3.66)
    lane6 = inter.lanes[0]
    assert lane6.lane_id == 6 and lane6.ingress and not lane6.egress
    assert [pytest.approx(p) for p in lane6.nodes_m] == [(13.81, 1.75), (42.18, 1.68)]  # cumulative cm
    assert [(c.lane_id, c.maneuvers, c.signal_group) for c in lane6.connections] == [
        (1, ("maneuverStraightAllowed",), 6), (3, ("maneuverLeftAllowed",), 6)]
    assert inter.speed_limits[0][0] == "vehicleMaxSpeed"
    assert inter.speed_limits[0][1] == pytest.approx(22.36)  # 1118 x 0.02 m/s
