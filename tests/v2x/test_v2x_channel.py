"""The channel: exact byte accounting, a packer that never exceeds the budget, rate
slots, range, and latency/loss statistics that match their configuration (seeded)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopdrive.v2x.channel import Channel, FixedFrame, TokenBucket
from coopdrive.v2x.config import ChannelConfig, GilbertElliottConfig, LinkConfig, SdsmConfig, SenderLinkConfig
from coopdrive.v2x.errors import V2XValueError
from coopdrive.v2x.geodesy import GeoOrigin
from coopdrive.v2x.messages import ObjectClass
from coopdrive.v2x.samples import sample_object
from coopdrive.v2x.sdsm import decode_sdsm
from coopdrive.v2x.writer import SdsmWriter

ORIGIN = GeoOrigin(42.28, -83.74, 250.0)
QUIET = dict(loss="none", latency_s=0.0, jitter_s=0.0)


def channel(seed: int = 0, **link) -> Channel:
    return Channel(ChannelConfig(default=LinkConfig(**link)), np.random.default_rng(seed))


def writer(content: str = "minimal", max_objects: int = 16) -> SdsmWriter:
    return SdsmWriter(SdsmConfig(content=content, max_objects=max_objects), ORIGIN, (0.0, 0.0, 0.0), b"RSU0")


def test_token_bucket_by_hand():
    b = TokenBucket(1000.0, 600)
    assert b.available(0.0) == 600  # starts full
    b.take(550, 0.0)
    assert b.available(0.0) == 50
    assert b.available(0.5) == 550  # 50 + 0.5 s x 1000 B/s
    b.take(550, 0.5)
    assert b.available(1.0) == 500
    assert b.available(1.5) == 600  # capped at the burst size
    with pytest.raises(V2XValueError, match="700 B requested"):
        b.take(700, 1.5)


def test_budget_refusals_follow_the_bucket_exactly():
    ch = channel(budget_bytes_per_s=1000.0, burst_bytes=600, rate_hz=2.0, **QUIET)
    frame = FixedFrame(bytes(550))
    statuses = [ch.send(0.5 * k, "rsu_0", frame, (0, 0), {"ego_0": (1, 0)}).status for k in range(6)]
    # tokens before each send: 600, 550, 500 (refused), 600, 550, 500 (refused)
    assert statuses == ["sent", "sent", "over_budget", "sent", "sent", "over_budget"]
    s = ch.stats()["rsu_0"]
    assert (s["messages_sent"], s["bytes_sent"], s["refused_budget"]) == (4, 4 * 550, 2)
    got = ch.deliver(3.0, "ego_0")
    assert sum(len(d.frame) for d in got) == 2200 == ch.bytes_received("ego_0")


def test_packer_fills_the_budget_with_exact_sizes():
    # minimal SDSM: header 224 bits (28 B) + 128 bits (16 B) per object, frame + 3 B
    # below 128 B of payload: k objects -> 31 + 16 k bytes; 4 objects = 95 B <= 100 < 111
    ch = channel(budget_bytes_per_s=100.0, burst_bytes=100, **QUIET)
    objs = [sample_object(i) for i in range(10)]
    r = ch.send(0.0, "rsu_0", writer().packer(0.0, objs), (0, 0), {"ego_0": (5, 5)})
    assert r.status == "sent" and r.items == (0, 1, 2, 3) and len(r.frame) == 95
    assert [o.object_id for o in decode_sdsm(r.frame).objects] == [100, 101, 102, 103]
    assert ch.available_bytes(0.0, "rsu_0") == 5


def test_packer_skips_an_object_that_does_not_fit_for_smaller_ones():
    # vehicle content: vehicle 199 bits, pedestrian 154 bits; header 224 bits
    w = writer("vehicle")
    objs = [sample_object(0), sample_object(1, ObjectClass.PEDESTRIAN), sample_object(2),
            sample_object(3, ObjectClass.PEDESTRIAN)]
    p = w.packer(0.0, objs)
    assert p.bits == [199, 154, 199, 154]
    # 224 + 199 + 154 = 577 bits -> 73 B -> frame 76 B; + a vehicle -> 776 bits -> 97 -> 100 B;
    # + a pedestrian instead -> 731 bits -> 92 B -> 95 B
    packed = p.pack(99)
    assert packed.items == (0, 1, 3) and len(packed.frame) == 95 == p.frame_size((0, 1, 3))
    assert p.pack(1e9).items == (0, 1, 2, 3)
    assert p.pack(50) is None  # nothing fits: a lone pedestrian is 224 + 154 bits -> 48 + 3 = 51 B


def test_packer_never_exceeds_the_budget_and_is_greedy():
    rng = np.random.default_rng(5)
    classes = list(ObjectClass)
    for trial in range(60):
        content = ("minimal", "vehicle", "full")[trial % 3]
        w = writer(content, max_objects=int(rng.integers(1, 20)))
        objs = [sample_object(i, classes[rng.integers(len(classes))]) for i in range(int(rng.integers(1, 30)))]
        p = w.packer(0.0, objs)
        budget = int(rng.integers(20, 1200))
        packed = p.pack(budget)
        if packed is None:
            assert all(p.frame_size([i]) > budget for i in range(len(objs)))
            continue
        assert len(packed.frame) <= budget
        assert len(packed.frame) == p.frame_size(packed.items)
        assert len(decode_sdsm(packed.frame).objects) == len(packed.items)
        if len(packed.items) < w.config.max_objects:
            for j in set(range(len(objs))) - set(packed.items):
                if j > packed.items[-1]:
                    assert p.frame_size(sorted([*packed.items, j])) > budget


def test_rate_slots():
    ch = channel(rate_hz=2.0, budget_bytes_per_s=math.inf, **QUIET)
    f = FixedFrame(bytes(10))
    rx = {"ego_0": (0, 0)}
    assert ch.due(0.0, "rsu_0")
    assert ch.send(0.0, "rsu_0", f, (0, 0), rx).status == "sent"
    assert not ch.due(0.25, "rsu_0")
    assert ch.send(0.25, "rsu_0", f, (0, 0), rx).status == "rate_limited"
    t = 0.1 * 5  # 0.5000000000000001 or 0.49999999999999994: the slot opens either way
    assert ch.send(t, "rsu_0", f, (0, 0), rx).status == "sent"
    assert ch.stats()["rsu_0"]["refused_rate"] == 1


def test_range_limits_delivery():
    ch = channel(range_m=300.0, **QUIET)
    r = ch.send(0.0, "rsu_0", FixedFrame(b"abc"), (0.0, 0.0), {"near": (299.0, 0.0), "far": (0.0, 301.0)})
    assert r.scheduled == ("near",) and r.out_of_range == ("far",)
    assert len(ch.deliver(0.0, "near")) == 1 and ch.deliver(0.0, "far") == []
    assert ch.stats()["rsu_0"]["receivers"]["far"]["messages_out_of_range"] == 1


def test_fixed_latency_and_delivery_order():
    ch = channel(latency_s=0.1, jitter_s=0.0, loss="none", rate_hz=10.0)
    for k in range(3):
        ch.send(0.1 * k, "rsu_0", FixedFrame(bytes([k])), (0, 0), {"ego_0": (0, 0)})
        if k == 0:
            assert ch.deliver(0.05, "ego_0") == []
    got = ch.deliver(0.3, "ego_0")
    assert [d.frame for d in got] == [b"\x00", b"\x01", b"\x02"]
    assert [round(d.arrival_s - d.sent_s, 12) for d in got] == [0.1, 0.1, 0.1]
    assert ch.in_flight("ego_0") == 0


def _run(ch: Channel, n: int, receivers: dict) -> dict[str, list]:
    out = {r: [] for r in receivers}
    frame = FixedFrame(bytes(100))
    for k in range(n):
        t = 0.5 * k
        ch.send(t, "rsu_0", frame, (0, 0), receivers)
        for r in receivers:
            out[r] += ch.deliver(t + 0.49, r)
    return out


def test_latency_statistics_match_the_configuration():
    ch = channel(seed=1, latency_s=0.02, jitter_s=0.03, loss="none", budget_bytes_per_s=math.inf)
    got = _run(ch, 8000, {"ego_0": (0, 0)})["ego_0"]
    lat = np.array([d.arrival_s - d.sent_s for d in got])
    assert len(lat) == 8000
    assert lat.min() >= 0.02 - 1e-12 and lat.max() <= 0.05 + 1e-12
    assert lat.mean() == pytest.approx(0.035, abs=0.001)  # fixed + jitter / 2
    assert lat.std() == pytest.approx(0.03 / math.sqrt(12), rel=0.05)  # uniform jitter


def test_independent_loss_rate():
    ch = channel(seed=2, loss="independent", loss_prob=0.2, budget_bytes_per_s=math.inf)
    _run(ch, 20000, {"ego_0": (0, 0), "ego_1": (10, 0)})
    for r in ("ego_0", "ego_1"):
        s = ch.stats()["rsu_0"]["receivers"][r]
        assert s["messages_lost"] / 20000 == pytest.approx(0.2, abs=0.01)
        assert s["messages_lost"] + s["messages_received"] == 20000


def test_gilbert_elliott_loss_rate_and_burst_length():
    ge = GilbertElliottConfig(p_good_to_bad=0.05, p_bad_to_good=0.25, loss_good=0.0, loss_bad=1.0)
    assert ge.mean_loss == pytest.approx(1 / 6)
    ch = channel(seed=3, loss="gilbert_elliott", gilbert_elliott=ge, budget_bytes_per_s=math.inf)
    got = _run(ch, 40000, {"ego_0": (0, 0)})["ego_0"]
    received = np.zeros(40000, dtype=bool)
    received[[round(d.sent_s / 0.5) for d in got]] = True
    lost = ~received
    assert lost.mean() == pytest.approx(1 / 6, abs=0.015)
    # losses come in bursts of mean length 1 / p_bad_to_good = 4 messages
    starts = np.flatnonzero(lost & ~np.concatenate([[False], lost[:-1]]))
    assert lost.sum() / len(starts) == pytest.approx(4.0, rel=0.1)
    # independent losses at the same rate would have bursts of 1 / (1 - 1/6) = 1.2
    assert lost.sum() / len(starts) > 3.0


def test_same_seed_same_deliveries_bit_for_bit():
    kw = dict(loss="gilbert_elliott", latency_s=0.01, jitter_s=0.05, budget_bytes_per_s=math.inf)
    rx = {"ego_0": (0, 0), "ego_1": (50, 0)}
    a = _run(channel(seed=9, **kw), 500, rx)
    b = _run(channel(seed=9, **kw), 500, rx)
    c = _run(channel(seed=10, **kw), 500, rx)
    assert a == b
    assert a != c


def test_per_sender_links_and_counters_add_up():
    cfg = ChannelConfig(
        default=LinkConfig(loss="independent", loss_prob=0.3, latency_s=0.2, jitter_s=0.0, rate_hz=2.0),
        per_sender=(SenderLinkConfig("rsu_1", LinkConfig(loss="none", latency_s=0.0, jitter_s=0.0)),),
    )
    ch = Channel(cfg, np.random.default_rng(4))
    rx = {"ego_0": (0, 0), "ego_1": (1000, 0)}
    for k in range(400):
        t = 0.5 * k
        ch.send(t, "rsu_0", FixedFrame(bytes(60)), (0, 0), rx)
        ch.send(t, "rsu_1", FixedFrame(bytes(70)), (0, 0), rx)
        ch.deliver(t, "ego_0")
        ch.deliver(t, "ego_1")
    ch.deliver(400.0, "ego_0")  # everything in flight has arrived
    ch.deliver(400.0, "ego_1")
    for sender, size in (("rsu_0", 60), ("rsu_1", 70)):
        s = ch.stats()[sender]
        assert s["bytes_sent"] == size * s["messages_sent"] == size * 400
        for name, r in s["receivers"].items():
            assert r["messages_received"] + r["messages_lost"] + r["messages_out_of_range"] == 400
            assert r["bytes_received"] == size * r["messages_received"]
    assert ch.stats()["rsu_1"]["receivers"]["ego_0"]["messages_received"] == 400
    assert ch.stats()["rsu_0"]["receivers"]["ego_1"]["messages_out_of_range"] == 400
    assert ch.bytes_received("ego_0") == 70 * 400 + 60 * ch.stats()["rsu_0"]["receivers"]["ego_0"]["messages_received"]


def test_empty_offer_and_time_checks():
    ch = channel(**QUIET)
    assert ch.send(0.0, "rsu_0", writer().packer(0.0, []), (0, 0), {"ego_0": (0, 0)}).status == "empty"
    ch.send(1.0, "rsu_0", FixedFrame(b"x"), (0, 0), {})
    with pytest.raises(V2XValueError, match=r"^now_s=0\.5 is before the channel's last time 1\.0$"):
        ch.deliver(0.5, "ego_0")
    with pytest.raises(TypeError, match="numpy.random.Generator"):
        Channel(ChannelConfig(), 42)


def test_message_counter_advances_per_sent_message():
    w = writer()
    ch = channel(budget_bytes_per_s=math.inf, **QUIET)
    counts = []
    for k in range(130):
        r = ch.send(0.5 * k, "rsu_0", w.packer(0.5 * k, [sample_object(0)]), (0, 0), {"ego_0": (0, 0)})
        counts.append(decode_sdsm(r.frame).header.msg_count)
    assert counts[:3] == [0, 1, 2] and counts[127:] == [127, 0, 1]
