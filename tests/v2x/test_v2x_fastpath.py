"""The compiled fast paths (fastcheck, fastuper, the direct MessageFrame) against the
reference path (the schema walk, asn1tools' constraints checker and UPER codec): same
bits, same bytes, same decoded values, same errors."""

from __future__ import annotations

import enum

import numpy as np
import pytest

from coopdrive.v2x import codec, fastcheck, fastuper, samples, units as U
from coopdrive.v2x.bsm import bsm_to_j2735
from coopdrive.v2x.config import SdsmConfig
from coopdrive.v2x.errors import V2XError
from coopdrive.v2x.geodesy import GeoOrigin
from coopdrive.v2x.mapdata import map_to_j2735
from coopdrive.v2x.messages import DetectedObject, ObjectClass
from coopdrive.v2x.schema import (
    _Boolean, _Choice, _Enumerated, _Integer, _Null, _Octets, _Sequence, _SequenceOf, parsed_modules,
    schema,
)
from coopdrive.v2x.sdsm import sdsm_to_j2735
from coopdrive.v2x import writer as writer_module
from coopdrive.v2x.writer import SdsmWriter

TYPES = ("SensorDataSharingMessage", "BasicSafetyMessage", "MapData")
KIND_OF = {k.type_name: k.name for k in codec.KINDS.values()}


def strictly_equal(a, b) -> bool:
    """Equal with the same Python types all the way down (b'x' == bytearray(b'x') is not enough)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return list(a) == list(b) and all(strictly_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(strictly_equal(x, y) for x, y in zip(a, b))
    return a == b


def reference_bits(type_name, value):
    """The reference checkers' verdict: bits, or the error text."""
    try:
        bits = schema().check(type_name, value)
        codec.check_constraints(type_name, value)
        return bits
    except V2XError as e:
        return f"error: {e}"


def has_plain_form(node) -> bool:
    """Whether ``node`` has values the fast paths handle (not an open type or an OID)."""
    if isinstance(node, _Octets):
        return node.lo is not None and node.hi is not None
    if isinstance(node, _SequenceOf):
        return has_plain_form(node.element)
    if isinstance(node, _Sequence):
        return all(has_plain_form(child) for _, child, optional in node.members if not optional)
    if isinstance(node, _Choice):
        return any(has_plain_form(child) for _, child in node.members)
    return isinstance(node, (_Integer, _Boolean, _Null, _Enumerated))


def random_value(node, rng, depth=0):
    """A random value of ``node`` within every constraint (sizes kept small)."""
    if isinstance(node, _Integer):
        lo, hi = node.lo, node.hi
        return int(rng.choice([lo, hi, rng.integers(lo, hi, endpoint=True)]))
    if isinstance(node, _Boolean):
        return bool(rng.integers(2))
    if isinstance(node, _Null):
        return None
    if isinstance(node, _Enumerated):
        return node.root[rng.integers(len(node.root))]
    if isinstance(node, _Octets):
        n = int(rng.integers(node.lo, min(node.hi, node.lo + 6), endpoint=True))
        if node.kind == "IA5String":
            return "".join(chr(int(c)) for c in rng.integers(32, 127, n))
        if node.kind == "OCTET STRING":
            return bytes(rng.integers(0, 256, n, dtype=np.uint8))
        data = bytearray(rng.integers(0, 256, (n + 7) // 8, dtype=np.uint8).tobytes())
        if n % 8:
            data[-1] &= 0xFF << (8 - n % 8) & 0xFF  # unused bits clear, as a named-bit writer leaves them
        return (bytes(data), n)
    if isinstance(node, _SequenceOf):
        n = int(rng.integers(node.lo, min(node.hi, node.lo + (3 if depth < 3 else 0)), endpoint=True))
        return [random_value(node.element, rng, depth + 1) for _ in range(n)]
    if isinstance(node, _Sequence):
        out = {}
        for name, child, optional in node.members:
            if optional and not has_plain_form(child):  # e.g. regional: an open-type container
                continue
            if not optional or rng.random() < 0.6:
                out[name] = random_value(child, rng, depth + 1)
        return out
    if isinstance(node, _Choice):
        plain = [m for m in node.members if has_plain_form(m[1])]
        name, child = plain[rng.integers(len(plain))]
        return (name, random_value(child, rng, depth + 1))
    raise AssertionError(f"no generator for {type(node).__name__}")


def sample_values():
    values = [("SensorDataSharingMessage", sdsm_to_j2735(samples.sample_sdsm(20, mix), content))
              for mix in ("vehicles", "mixed") for content in ("minimal", "vehicle", "full")]
    values.append(("BasicSafetyMessage", bsm_to_j2735(samples.sample_bsm())))
    values.append(("MapData", map_to_j2735(samples.sample_map())))
    return values


def seeded_values(n=25):
    rng = np.random.default_rng(13)
    return [(t, random_value(schema().node(t), rng)) for t in TYPES for _ in range(n)]


def test_the_modules_use_only_what_the_fast_paths_model():
    # A permitted alphabet (FROM), an inner subtype (WITH COMPONENTS), a DEFAULT or
    # explicit tags would be checked or encoded by asn1tools in ways the generated code
    # does not know: any of them appearing must fail here, not silently diverge.
    keys = set()

    def walk(d):
        keys.update(d)
        for m in d.get("members", []) or []:
            for item in (m if isinstance(m, list) else [m]):
                if item is not None:
                    walk(item)
        if isinstance(d.get("element"), dict):
            walk(d["element"])

    for module in parsed_modules().values():
        assert module["tags"] == "AUTOMATIC"
        for d in module["types"].values():
            walk(d)
    assert keys <= {"type", "name", "tag", "optional", "restricted-to", "members", "size", "values",
                    "element", "named-bits"}


@pytest.mark.parametrize("type_name,value", sample_values() + seeded_values(), ids=lambda x: x if isinstance(x, str) else "")
def test_plain_values_take_the_fast_path_with_identical_bits_and_bytes(type_name, value):
    bits = fastcheck.fast_bits(type_name, value)
    assert bits is not None
    assert bits == reference_bits(type_name, value)
    ref = codec.uper().encode(type_name, value)
    assert fastuper.encode(type_name, value) == ref
    assert codec.payload_bytes_of(bits) == len(ref)
    decoded, read = fastuper.decode(type_name, ref)
    assert strictly_equal(decoded, codec.uper().decode(type_name, ref))
    assert read == bits


def test_interop_recordings_decode_and_reencode_identically(sdsm_vectors, map_vector):
    for frame in [*sdsm_vectors, map_vector]:
        kind, payload = codec.unwrap(frame)
        decoded, bits = fastuper.decode(kind.type_name, payload)
        assert strictly_equal(decoded, codec.uper().decode(kind.type_name, payload))
        assert bits == reference_bits(kind.type_name, decoded) == fastcheck.fast_bits(kind.type_name, decoded)
        assert fastuper.encode(kind.type_name, decoded) == payload


class Level(enum.IntEnum):
    ONE = 1


def mutations(value, rng):
    """Values one edit away from ``value``: out of range, wrong types, unknown or missing
    members, unknown names, extension markers (None) where a decoder could put them."""
    paths = []

    def collect(v, path):
        paths.append(path)
        if isinstance(v, dict):
            for k, x in v.items():
                collect(x, path + (k,))
        elif isinstance(v, list):
            for i, x in enumerate(v[:2]):
                collect(x, path + (i,))
        elif isinstance(v, tuple) and len(v) == 2 and isinstance(v[0], str):
            collect(v[1], path + (1,))

    collect(value, ())

    def edited(path, f):
        def go(v, p):
            if not p:
                return f(v)
            if isinstance(v, dict):
                return {k: (go(x, p[1:]) if k == p[0] else x) for k, x in v.items()}
            if isinstance(v, list):
                return [go(x, p[1:]) if i == p[0] else x for i, x in enumerate(v)]
            return (v[0], go(v[1], p[1:]))
        return go(value, path)

    def edits(v):
        if isinstance(v, bool):
            return [1, None]
        if isinstance(v, int):
            return [v + 1, v - 1, v + 1000, -v - 1, float(v), True, np.int64(v), Level.ONE, str(v)]
        if isinstance(v, str):
            return [v + "x", None, 3, v.upper()]
        if isinstance(v, bytes):
            return [v + b"\0", v[:-1], bytearray(v), list(v)]
        if isinstance(v, dict):
            first = next(iter(v), None)
            return [{**v, "bogus": 1}, {k: x for k, x in v.items() if k != first}, list(v.values()), None]
        if isinstance(v, list):
            return [v + v, v[:0], tuple(v), (v * 257)[:257]]
        if isinstance(v, tuple):
            return [(None, v[1]), ("bogus", v[1]), list(v), (v[0],)]
        return [0]

    for path in [paths[i] for i in rng.choice(len(paths), min(len(paths), 40), replace=False)]:
        for make in edits(_at(value, path)):
            yield edited(path, lambda _x, m=make: m)


def _at(value, path):
    for p in path:
        value = value[p] if not isinstance(value, tuple) else value[1]
    return value


@pytest.mark.parametrize("type_name,value", sample_values()[::2] + seeded_values(2))
def test_the_fast_paths_accept_nothing_the_reference_rejects(type_name, value):
    rng = np.random.default_rng(5)
    accepted = rejected = 0
    for bad in mutations(value, rng):
        ref = reference_bits(type_name, bad)
        fast = fastcheck.fast_bits(type_name, bad)
        if fast is not None:
            assert fast == ref
            accepted += 1
        rejected += isinstance(ref, str)
        encoded = fastuper.encode(type_name, bad)
        if encoded is not None:
            assert not isinstance(ref, str)
            assert encoded == codec.uper().encode(type_name, bad)
    assert rejected > 20  # the mutations do exercise the refusals


def reference_path(monkeypatch):
    """Switch the fast paths off: the codec runs as it did before they existed."""
    monkeypatch.setattr(codec, "fast_bits", lambda *_: None)
    monkeypatch.setattr(writer_module, "fast_bits", lambda *_: None)
    monkeypatch.setattr(fastuper, "encode", lambda *_: None)
    monkeypatch.setattr(fastuper, "decode", lambda *_: None)
    monkeypatch.setattr(codec, "_plain_frame", lambda *_: None)


def outcome(f, *args):
    try:
        return ("ok", f(*args))
    except V2XError as e:
        return (type(e).__name__, str(e), e.path)


def corrupted(frame, rng, n):
    """Bit flips, truncations, extensions and raw noise of a valid frame."""
    out = []
    for _ in range(n):
        b = bytearray(frame)
        how = rng.integers(4)
        if how == 0:
            for _ in range(rng.integers(1, 4)):
                i = rng.integers(8 * len(b))
                b[i // 8] ^= 0x80 >> (i % 8)
        elif how == 1:
            b = b[: rng.integers(0, len(b))]
        elif how == 2:
            b += bytes(rng.integers(0, 256, rng.integers(1, 3), dtype=np.uint8))
        else:
            b[3:] = bytes(rng.integers(0, 256, len(b) - 3, dtype=np.uint8))
        out.append(bytes(b))
    return out


def test_decoding_good_and_bad_frames_matches_the_reference_path(monkeypatch, sdsm_vectors, map_vector):
    rng = np.random.default_rng(7)
    frames = [codec.encode(KIND_OF[t], v) for t, v in sample_values()]
    frames += [*sdsm_vectors, map_vector]
    inputs = frames + [c for f in frames for c in corrupted(f, rng, 12)]
    fast = [outcome(codec.decode, f) for f in inputs]
    fast_unwrap = [outcome(codec.unwrap, f) for f in inputs]
    reference_path(monkeypatch)
    ref = [outcome(codec.decode, f) for f in inputs]
    assert [outcome(codec.unwrap, f) for f in inputs] == fast_unwrap
    for a, b in zip(fast, ref):
        assert a[0] == b[0] and (strictly_equal(a[1], b[1]) if a[0] == "ok" else a == b)
    assert sum(r[0] == "ok" for r in ref) >= len(frames) and sum(r[0] != "ok" for r in ref) > 50


@pytest.mark.parametrize("n", [0, 1, 5, 127, 128, 129, 300, 4000, 16383])
def test_wrap_writes_asn1tools_messageframe(n):
    payload = bytes(range(256)) * (n // 256) + bytes(range(n % 256))
    for kind in codec.KINDS.values():
        ref = codec.uper().encode("MessageFrame", {"messageId": kind.message_id, "value": payload})
        assert codec.wrap(kind.name, payload) == ref
        if n:
            assert codec.unwrap(ref) == (kind, payload)


def test_bad_values_raise_the_reference_errors_when_encoding(monkeypatch):
    rng = np.random.default_rng(3)
    cases = [(t, bad) for t, v in sample_values()[::3] for bad in mutations(v, rng)]
    fast = [outcome(codec.encode, KIND_OF[t], v) for t, v in cases]
    reference_path(monkeypatch)
    assert [outcome(codec.encode, KIND_OF[t], v) for t, v in cases] == fast
    assert sum(f[0] != "ok" for f in fast) > 20


def random_objects(rng, n):
    classes = list(ObjectClass)
    return [DetectedObject(
        object_id=int(rng.integers(65536)), object_class=classes[rng.integers(len(classes))],
        east_m=float(rng.uniform(-300, 300)), north_m=float(rng.uniform(-300, 300)), up_m=float(rng.uniform(-3, 3)),
        speed_mps=float(rng.uniform(0, 30)), heading_rad=float(rng.uniform(-3.2, 3.2)),
        length_m=float(rng.uniform(0.5, 12)), width_m=float(rng.uniform(0.5, 3)), height_m=float(rng.uniform(1, 4)),
        time_offset_s=float(rng.uniform(-1, 0)), pos_sigma_m=float(rng.uniform(0, 3)),
        speed_sigma_mps=float(rng.uniform(0, 2)), heading_sigma_rad=float(rng.uniform(0, 0.3)),
    ) for _ in range(n)]


@pytest.mark.parametrize("content", ["minimal", "vehicle", "full"])
def test_packer_frames_match_the_reference_path_for_each_content_level(monkeypatch, content):
    # Two writers of different content levels in one process: the compiled functions
    # are per ASN.1 type, not per configuration, so each must still write exactly the
    # reference bytes and pick the same objects for each budget.
    origin = GeoOrigin(42.3, -83.7, 250.0)
    rng = np.random.default_rng(11)
    offers = [random_objects(rng, int(rng.integers(1, 30))) for _ in range(6)]
    budgets = [60, 150, 400, 1000, 1e9]

    def frames():
        out = []
        for config in (SdsmConfig(content=content), SdsmConfig(content="minimal", max_objects=7)):
            writer = SdsmWriter(config, origin, (10.0, -5.0, 6.0), b"RSU0")
            for k, objects in enumerate(offers):
                for budget in budgets:
                    packed = writer.packer(0.5 * k, objects).pack(budget)
                    out.append(None if packed is None else (packed.frame, packed.items))
        return out

    fast = frames()
    reference_path(monkeypatch)
    assert frames() == fast
    assert sum(f is not None for f in fast) > 20


def test_confidence_lookup_matches_the_scan_it_replaces():
    rng = np.random.default_rng(2)
    for scale in (U.POSITION_CONFIDENCE, U.TIME_CONFIDENCE, U.SPEED_CONFIDENCE, U.HEADING_CONFIDENCE,
                  U.SIZE_CONFIDENCE, U.YAW_RATE_CONFIDENCE):
        sigmas = [*scale.bounds, *(b * (1 + 1e-12) for b in scale.bounds), 0.0,
                  *np.exp(rng.uniform(-30, 8, 200)).tolist()]
        for sigma in sigmas:
            best = 0
            for i, bound in enumerate(scale.bounds, start=1):
                if bound >= sigma and (best == 0 or bound < scale.bounds[best - 1]):
                    best = i
            assert scale.from_sigma(sigma) == scale.names[best]
            assert scale.to_sigma(scale.names[best]) == (None if best == 0 else scale.bounds[best - 1])
    with pytest.raises(V2XError, match="is not one of"):
        U.SPEED_CONFIDENCE.to_sigma(["unhashable"])


def integer_fields(node, value, path=()):
    """(path, node) of every INTEGER in ``value`` whose field carries more than its range."""
    if isinstance(node, _Integer):
        if node.hi < node.lo + (1 << node.root_bits) - 1:
            yield path, node
    elif isinstance(node, _Sequence):
        for name, child, _ in node.members:
            if name in value:
                yield from integer_fields(child, value[name], path + (name,))
    elif isinstance(node, _SequenceOf):
        for i, item in enumerate(value[:2]):
            yield from integer_fields(node.element, item, path + (i,))
    elif isinstance(node, _Choice):
        child = dict(node.members)[value[0]]
        yield from integer_fields(child, value[1], path + (1,))


def replaced(value, path, new):
    if not path:
        return new
    head, rest = path[0], path[1:]
    if isinstance(value, dict):
        return {k: (replaced(x, rest, new) if k == head else x) for k, x in value.items()}
    if isinstance(value, list):
        return [replaced(x, rest, new) if i == head else x for i, x in enumerate(value)]
    return (value[0], replaced(value[1], rest, new))


def test_decoded_integers_beyond_their_range_get_the_reference_errors(monkeypatch):
    # UPER gives e.g. Heading (0..28800) a 15-bit field: bytes can carry 28801..32767,
    # which asn1tools decodes and the checks must reject, naming the field.
    frames = []
    for type_name, value in sample_values():
        for path, node in integer_fields(schema().node(type_name), value):
            bad = replaced(value, path, node.hi + 1)
            payload = codec.uper().encode(type_name, bad)  # asn1tools encodes without checking ranges
            frames.append(codec.wrap(KIND_OF[type_name], payload))
    fast = [outcome(codec.decode, f) for f in frames]
    reference_path(monkeypatch)
    assert [outcome(codec.decode, f) for f in frames] == fast
    assert len(frames) > 20 and all(f[0] == "V2XDecodeError" for f in fast)
