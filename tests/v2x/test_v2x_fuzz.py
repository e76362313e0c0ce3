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


def test_fuzzed_sdsm_frames_convert_to_si_or_raise(seeds):
    rng = np.random.default_rng(7)
    for _ in range(1500):
        v = bytearray(seeds[rng.integers(6)])
        i = int(rng.integers(16, 8 * len(v)))
        v[i // 8] ^= 0x80 >> (i % 8)
        try:
            decode_sdsm(bytes(v))
        except V2XError:
            pass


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
    junk = [None, -1, 10 ** 9, "x", [], {}, 1.5, True, "ff" * 5]
    for _ in range(600):
        d = json.loads(json.dumps(doc))
        path = leaves[rng.integers(len(leaves))]
        node = d
        for p in path[:-1]:
            node = node[p]
        node[path[-1]] = junk[rng.integers(len(junk))]
        try:
            codec.from_json(json.dumps(d))
        except V2XError:
            pass
