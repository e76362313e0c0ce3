"""The receive side's columns (receive_sdsm) against the SI objects (decode_sdsm), and
the token builder on columns against the per-object rules it replaced, bit for bit."""

from __future__ import annotations

import dataclasses
import math
from datetime import timedelta

import numpy as np
import pytest

from coopdrive.geometry import rotate, world_to_frame
from coopdrive.v2x import codec
from coopdrive.v2x.config import TokenConfig
from coopdrive.v2x.errors import V2XError
from coopdrive.v2x.geodesy import GeoOrigin, Pose
from coopdrive.v2x.messages import DetectedObject, ObjectClass, Sdsm
from coopdrive.v2x.samples import SAMPLE_TIME, sample_sdsm
from coopdrive.v2x.sdsm import decode_sdsm, encode_sdsm
from coopdrive.v2x.sdsm_received import ObjectColumns, ReceivedSdsm, receive_sdsm
from coopdrive.v2x.tokens import CLASS_DEFAULT_SIZE, TOKEN_DIM, TokenFeature, _ONE_HOT, message_time_s, object_tokens

ORIGIN = GeoOrigin(42.2808, -83.7431, 250.0)  # near sample_sdsm's reference position
EPOCH = SAMPLE_TIME - timedelta(seconds=10)  # the samples' time stamp is at t = 10 s


def random_object(rng: np.random.Generator, object_id: int) -> DetectedObject:
    def maybe(x):
        return None if rng.random() < 0.25 else x

    size = [maybe(float(rng.choice([0.0, rng.uniform(0.1, 6.3)], p=[0.1, 0.9]))) for _ in range(3)]
    return DetectedObject(
        object_id=object_id, object_class=ObjectClass(int(rng.integers(0, 5))),
        east_m=float(rng.uniform(-300, 300)), north_m=float(rng.uniform(-300, 300)),
        up_m=maybe(float(rng.uniform(-5, 5))),
        speed_mps=maybe(float(rng.choice([0.0, rng.uniform(0, 40), 200.0]))),  # 200: saturates
        heading_rad=maybe(float(rng.choice([0.0, np.pi, -np.pi, rng.uniform(-4, 4)]))),
        length_m=size[0], width_m=size[1], height_m=size[2],
        time_offset_s=float(rng.uniform(-1.4, 1.4)),
    )


def random_sdsm(rng: np.random.Generator, source: bytes = b"RSU1", n: int | None = None,
                stamp_s: float | None = 10.0) -> Sdsm:
    header = sample_sdsm(1).header
    header = dataclasses.replace(
        header, source_id=source, ref_alt_m=None if rng.random() < 0.3 else header.ref_alt_m,
        time_utc=None if stamp_s is None else EPOCH + timedelta(seconds=stamp_s))
    n = int(rng.integers(1, 20)) if n is None else n
    return Sdsm(header, tuple(random_object(rng, int(rng.integers(0, 8))) for _ in range(n)))


def assert_columns_equal(a: ObjectColumns, b: ObjectColumns) -> None:
    assert a.object_id == b.object_id
    for field in ObjectColumns._fields[1:]:
        x, y = getattr(a, field), getattr(b, field)
        assert x.dtype == y.dtype and x.shape == y.shape, field
        np.testing.assert_array_equal(x, y, err_msg=field)  # NaN equals NaN here; values to the bit


def assert_receives_as_decoded(frame: bytes) -> None:
    got, want = receive_sdsm(frame), decode_sdsm(frame)
    assert_columns_equal(got.columns, ObjectColumns.of_objects(want.objects))
    assert got.sdsm() == want and got.header == want.header


@pytest.mark.parametrize("content", ["minimal", "vehicle", "full"])
def test_columns_equal_the_si_objects_of_seeded_messages(content):
    rng = np.random.default_rng({"minimal": 1, "vehicle": 2, "full": 3}[content])
    for _ in range(30):
        assert_receives_as_decoded(encode_sdsm(random_sdsm(rng), content))
    for mix in ("vehicles", "mixed"):
        assert_receives_as_decoded(encode_sdsm(sample_sdsm(16, mix), content))


def test_columns_of_a_known_object():
    obj = DetectedObject(object_id=3, object_class=ObjectClass.CYCLIST, east_m=12.34, north_m=-5.0, up_m=None,
                         speed_mps=None, heading_rad=math.pi / 2, time_offset_s=-0.25)
    c = receive_sdsm(encode_sdsm(Sdsm(sample_sdsm(1).header, (obj,)), "vehicle")).columns
    assert c.object_id == [3] and c.object_class.tolist() == [ObjectClass.CYCLIST]
    assert c.east_m[0] == pytest.approx(12.3) and c.north_m[0] == -5.0 and math.isnan(c.up_m[0])
    assert math.isnan(c.speed_mps[0]) and c.heading_rad[0] == pytest.approx(math.pi / 2)
    assert c.time_offset_s[0] == -0.25 and np.isnan(c.size_m).all() and c.velocity_en.tolist() == [[0.0, 0.0]]


def test_vru_basic_types_and_mispaired_optional_data_read_as_the_scalar_path_reads_them():
    """Other senders write what ours never does: an animal as a VRU, a VRU's data on a vehicle."""
    objs = tuple(DetectedObject(object_id=i, object_class=c, east_m=1.0, north_m=2.0)
                 for i, c in enumerate((ObjectClass.PEDESTRIAN, ObjectClass.CYCLIST, ObjectClass.VEHICLE)))
    _, value = codec.decode(encode_sdsm(Sdsm(sample_sdsm(1).header, objs), "vehicle"), "sdsm")
    value["objects"][0]["detObjOptData"] = ("detVRU", {"basicType": "anANIMAL"})
    value["objects"][2]["detObjOptData"] = ("detVRU", {"basicType": "aPEDALCYCLIST"})
    frame = codec.encode("sdsm", value)
    assert_receives_as_decoded(frame)
    assert receive_sdsm(frame).columns.object_class.tolist() == [ObjectClass.ANIMAL, ObjectClass.CYCLIST,
                                                                 ObjectClass.CYCLIST]


def test_columns_equal_the_si_objects_of_the_interop_recordings(sdsm_vectors):
    for frame in sdsm_vectors:
        assert_receives_as_decoded(frame)


def test_malformed_frames_raise_what_decode_sdsm_raises(sdsm_vectors):
    rng = np.random.default_rng(11)
    seeds = [*sdsm_vectors, encode_sdsm(sample_sdsm(16, "mixed"), "full"), encode_sdsm(random_sdsm(rng), "vehicle")]
    outcomes = {"same error": 0, "same message": 0}
    for k in range(600):
        v = bytearray(seeds[k % len(seeds)])
        if k % 5 == 0:
            v = v[: int(rng.integers(0, len(v)))]  # truncated
        else:
            for _ in range(int(rng.integers(1, 3))):
                i = int(rng.integers(8 * len(v)))
                v[i // 8] ^= 0x80 >> (i % 8)
        try:
            want = decode_sdsm(bytes(v))
        except V2XError as e:
            with pytest.raises(type(e)) as got:
                receive_sdsm(bytes(v))
            assert str(got.value) == str(e)
            outcomes["same error"] += 1
            continue
        assert_receives_as_decoded(bytes(v))
        assert receive_sdsm(bytes(v)).sdsm() == want
        outcomes["same message"] += 1
    assert outcomes["same error"] > 100 and outcomes["same message"] > 50


def test_objects_are_built_on_first_use_only():
    frame = encode_sdsm(sample_sdsm(4), "full")
    msg = receive_sdsm(frame)
    assert msg._objects is None  # nothing built yet
    assert msg.objects == decode_sdsm(frame).objects and msg.objects is msg.objects


def reference_tokens(messages, ego: Pose, origin: GeoOrigin, now_s: float, config: TokenConfig, epoch):
    """The token rules one message and one object at a time, from the SI objects (the
    builder as first written)."""
    keys, measured, rows = [], [], []
    for msg in messages:
        h, objs = msg.header, msg.objects
        ref = GeoOrigin(h.ref_lat_deg, h.ref_lon_deg, origin.alt_m if h.ref_alt_m is None else h.ref_alt_m)
        up = np.array([0.0 if o.up_m is None else o.up_m for o in objs])
        wx, wy, wz = (np.atleast_1d(a) for a in ref.enu_to_enu(origin, np.array([o.east_m for o in objs]),
                                                               np.array([o.north_m for o in objs]), up))
        stamp = message_time_s(msg, epoch)
        t = np.array([now_s if stamp is None else stamp + o.time_offset_s for o in objs])
        age = now_s - t
        velocity = np.array([o.velocity_en for o in objs], dtype=np.float64).reshape(-1, 2)
        world = np.stack([wx, wy], axis=-1)
        if config.extrapolate:
            world = world + velocity * age[:, None]
        local = world_to_frame(world, (ego.x_m, ego.y_m), ego.heading_rad)
        local_v = rotate(velocity, -ego.heading_rad)
        for i, o in enumerate(objs):
            if age[i] > config.max_age_s or math.hypot(float(local[i, 0]), float(local[i, 1])) > config.max_range_m:
                continue
            d = CLASS_DEFAULT_SIZE[o.object_class]
            rel = 0.0 if o.heading_rad is None else o.heading_rad - ego.heading_rad
            row = np.zeros(TOKEN_DIM)
            row[TokenFeature.X:TokenFeature.Z] = local[i]
            row[TokenFeature.Z] = wz[i] - ego.z_m
            row[TokenFeature.LENGTH:TokenFeature.SIN_HEADING] = [o.length_m or d[0], o.width_m or d[1],
                                                                  o.height_m or d[2]]
            row[TokenFeature.SIN_HEADING], row[TokenFeature.COS_HEADING] = math.sin(rel), math.cos(rel)
            row[TokenFeature.VX:TokenFeature.IS_VEHICLE] = local_v[i]
            if o.object_class in _ONE_HOT:
                row[_ONE_HOT[o.object_class]] = 1.0
            keys.append((h.source_id, o.object_id))
            measured.append(t[i])
            rows.append(row)
    newest = {}
    for j, key in enumerate(keys):
        if key not in newest or measured[j] > measured[newest[key]]:
            newest[key] = j
    order = sorted(newest.items(), key=lambda kv: (math.hypot(rows[kv[1]][0], rows[kv[1]][1]), kv[0]))
    order = order[: config.max_tokens]
    tokens = np.zeros((config.max_tokens, TOKEN_DIM), dtype=np.float32)
    tokens[: len(order)] = [rows[j] for _, j in order] if order else np.zeros((0, TOKEN_DIM))
    return tokens, np.arange(config.max_tokens) < len(order), tuple(k for k, _ in order)


@pytest.mark.parametrize("config", [TokenConfig(), TokenConfig(extrapolate=False, max_tokens=5),
                                    TokenConfig(max_range_m=120.0, max_age_s=0.6)])
def test_tokens_from_columns_equal_the_per_object_rules(config):
    rng = np.random.default_rng(5)
    for trial in range(12):
        # several senders, repeated object ids (newest wins), stamps of several ages, one
        # message without a complete stamp
        msgs = [random_sdsm(rng, source=bytes([65 + s]) * 4, stamp_s=stamp)
                for s, stamp in zip(rng.integers(0, 2, 4), (9.2, 9.6, None, 10.0))]
        frames = [encode_sdsm(m, ("minimal", "vehicle", "full")[trial % 3]) for m in msgs]
        ego = Pose(*rng.uniform(-100, 100, 2), float(rng.uniform(-4, 4)), float(rng.uniform(-1, 1)))
        decoded = [decode_sdsm(f) for f in frames]
        want = reference_tokens(decoded, ego, ORIGIN, 10.1, config, EPOCH)
        received = [receive_sdsm(f) for f in frames]
        for inputs in (received, received, decoded):  # columns, columns placed before, SI messages
            got = object_tokens(inputs, ego, ORIGIN, 10.1, config, EPOCH)
            np.testing.assert_array_equal(got.tokens, want[0])
            np.testing.assert_array_equal(got.mask, want[1])
            assert got.keys == want[2] and got.tokens.dtype == np.float32
        assert want[1].any()  # the trial kept something to compare


def test_world_positions_are_kept_per_origin():
    msg = receive_sdsm(encode_sdsm(sample_sdsm(3), "vehicle"))
    first = msg.world_enu(ORIGIN)
    assert msg.world_enu(ORIGIN) is first and first.shape == (3, 3)
    other = GeoOrigin(42.2810, -83.7431, 250.0)  # 22 m further north
    np.testing.assert_allclose(msg.world_enu(other)[:, 1], first[:, 1] - 22.2, atol=0.1)
    assert isinstance(ReceivedSdsm.of_sdsm(sample_sdsm(2)).columns, ObjectColumns)
