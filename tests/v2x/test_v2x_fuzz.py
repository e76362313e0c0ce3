"""Bad bytes never crash or hang the decoder: thousands of truncated, bit-flipped and
random inputs each decode to a valid message or raise V2XError, nothing else."""

from __future__ import annotations

import json

import numpy as np
import pytest

from coopdrive.v2x import codec
from coopdrive.v2x.bsm import encode_bsm
from coopdrive.v2x.errors import V2XError
from coopdrive.v2x.mapdata import encode_map
from coopdrive.v2x.samples import sample_bsm, sample_map, sample_sdsm
from coopdrive.v2x.sdsm import decode_sdsm, encode_sdsm


@pytest.fixture(scope="module")
def seeds(sdsm_vectors, map_vector) -> list[bytes]:
    return [*sdsm_vectors, map_vector, encode_sdsm(sample_sdsm(16), "full"),
            encode_sdsm(sample_sdsm(16, "mixed"), "vehicle"), encode_bsm(sample_bsm()),
            encode_map(sample_map(8, 4, 2))]


def fuzz_cases(seeds: list[bytes], rng: np.random.Generator) -> list[bytes]:
    cases = [s[:n] for s in seeds for n in range(len(s))]  # every truncation
    for _ in range(2500):  # 1 to 3 flipped bits
        v = bytearray(seeds[rng.integers(len(seeds))])
        for _ in range(rng.integers(1, 4)):
            i = int(rng.integers(8 * len(v)))
            v[i // 8] ^= 0x80 >> (i % 8)
        cases.append(bytes(v))
    for _ in range(1500):  # random payloads, mostly inside a well-formed frame
        body = rng.integers(0, 256, int(rng.integers(0, 300)), dtype=np.uint8).tobytes()
        if rng.random() < 0.7:
            kind = ("sdsm", "bsm", "map")[rng.integers(3)]
            cases.append(codec.wrap(kind, body) if body else b"\x00\x29\x00")
        else:
            cases.append(body)
    return cases


def test_fuzzed_frames_decode_or_raise_v2x_error(seeds):
    cases = fuzz_cases(seeds, np.random.default_rng(20240601))
    assert len(cases) > 5000
    outcomes = {"decoded": 0, "rejected": 0}
    for data in cases:
        try:
            kind, value = codec.decode(data)
        except V2XError as e:
            assert str(e)  # a reason, one line
            assert "\n" not in str(e)
            outcomes["rejected"] += 1
            continue
        # whatever decodes is a valid message: it validates and re-encodes
        codec.validate(kind, value)
        assert codec.decode(codec.encode(kind, value)) == (kind, value)
        outcomes["decoded"] += 1
    assert outcomes["decoded"] > 100 and outcomes["rejected"] > 1000


# The optional-data choice the encoder writes for each objType (sdsm._optional_data).
OPTIONAL_DATA_OF = {"vehicle": "detVeh", "vru": "detVRU", "unknown": "detObst", "animal": "detObst"}


def paired_as_encoded(value: dict) -> bool:
    """Whether every object's detObjOptData is the one its objType gets when encoded."""
    return all(o.get("detObjOptData", (None,))[0] in (None, OPTIONAL_DATA_OF[o["detObjCommon"]["objType"]])
               for o in value["objects"])


def test_fuzzed_sdsm_frames_convert_to_si_or_raise(seeds):
    rng = np.random.default_rng(7)
    outcomes = {"rejected": 0, "round_trip": 0, "mispaired": 0}
    for _ in range(1500):
        v = bytearray(seeds[rng.integers(6)])
        i = int(rng.integers(16, 8 * len(v)))
        v[i // 8] ^= 0x80 >> (i % 8)
        try:
            msg = decode_sdsm(bytes(v))
        except V2XError as e:
            assert str(e) and "\n" not in str(e)
            outcomes["rejected"] += 1
            continue
        _, value = codec.decode(bytes(v), "sdsm")
        if paired_as_encoded(value):
            # the SI message re-encodes and decodes to itself, member for member
            assert decode_sdsm(encode_sdsm(msg, "full")) == msg
            outcomes["round_trip"] += 1
        else:
            # objType and optional data the encoder would not pair (V2X Hub's own
            # vectors do this; so does a flipped objType, e.g. a vehicle with an
            # obstacle's 40 m size): decode_sdsm accepts it, and re-encoding either
            # raises the encoder's V2XError naming the field or drops the foreign data.
            try:
                again = decode_sdsm(encode_sdsm(msg, "full"))
            except V2XError as e:
                assert "objects[" in str(e)
            else:
                assert again.header == msg.header and len(again.objects) == len(msg.objects)
            outcomes["mispaired"] += 1
    assert outcomes["rejected"] > 100 and outcomes["round_trip"] > 500, outcomes


def test_fuzzed_json_is_rejected_cleanly(sdsm_vectors):
    rng = np.random.default_rng(3)
    kind, value = codec.decode(sdsm_vectors[5])
    doc = json.loads(codec.to_json(kind, value))
    leaves = []

    def walk(node, path):
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, path + [k])
        elif isinstance(node, list):
            for i, v in enumerate(node):
                walk(v, path + [i])
        else:
            leaves.append(path)

    walk(doc, [])
    junk = [None, -1, 10 ** 9, "x", [], {}, 1.5, True, "ff" * 5, 0, 1]
    outcomes = {"rejected": 0, "round_trip": 0}
    for _ in range(600):
        d = json.loads(json.dumps(doc))
        path = leaves[rng.integers(len(leaves))]
        node = d
        for p in path[:-1]:
            node = node[p]
        node[path[-1]] = junk[rng.integers(len(junk))]
        try:
            got_kind, got = codec.from_json(json.dumps(d))
        except V2XError as e:
            assert str(e) and "\n" not in str(e)
            outcomes["rejected"] += 1
            continue
        # an accepted document is a valid message: the same through JSON and through UPER
        assert codec.from_json(codec.to_json(got_kind, got)) == (got_kind, got)
        assert codec.decode(codec.encode(got_kind, got)) == (got_kind, got)
        outcomes["round_trip"] += 1
    assert outcomes["rejected"] > 300 and outcomes["round_trip"] > 10, outcomes


def test_the_largest_legal_message_fits_the_frame_bound():
    largest_sdsm = encode_sdsm(sample_sdsm(256, "mixed"), "full")  # DetectedObjectList SIZE(1..256)
    assert len(largest_sdsm) <= codec.MAX_FRAME_BYTES
    assert codec.decode(largest_sdsm)[0] == "sdsm"
    longest = codec.wrap("map", bytes(codec.MAX_PAYLOAD_BYTES))  # the longest unfragmented frame
    assert len(longest) == codec.MAX_FRAME_BYTES
    assert codec.unwrap(longest)[1] == bytes(codec.MAX_PAYLOAD_BYTES)
    with pytest.raises(V2XError, match="needs a fragmented length; at most 16383"):
        codec.wrap("map", bytes(codec.MAX_PAYLOAD_BYTES + 1))


@pytest.mark.parametrize("size", [codec.MAX_FRAME_BYTES + 1, 4_000_000])
def test_a_frame_longer_than_any_message_is_refused_before_decoding(size, monkeypatch):
    def no_decoding():
        raise AssertionError("the decoder ran on an input longer than any frame")

    data = b"\x00\x29" + bytes(size - 2)  # an SDSM frame header, then zeros
    monkeypatch.setattr(codec, "uper", no_decoding)
    with pytest.raises(V2XError, match=rf"^MessageFrame: {size} bytes is longer than any frame \(at most 16387\)$"):
        codec.decode(data)
    with pytest.raises(V2XError, match=rf"^SDSM: a {size}-byte payload is longer than any frame carries"):
        codec.decode_payload("sdsm", data)
