"""The whole V2X path as the env drives it: world tracks -> SDSM writer -> channel ->
decode -> 13-dim tokens, which put the objects where they are (truth) in the ego frame."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopdrive.sim.truth import ObjectClass
from coopdrive.v2x.channel import Channel
from coopdrive.v2x.config import ChannelConfig, LinkConfig, SdsmConfig, TokenConfig
from coopdrive.v2x.errors import V2XValueError
from coopdrive.v2x.geodesy import GeoOrigin, Pose
from coopdrive.v2x.sdsm import decode_sdsm
from coopdrive.v2x.tokens import object_tokens
from coopdrive.v2x.writer import SdsmWriter

ORIGIN = GeoOrigin(31.2304, 121.4737, 4.0)


def scene():
    ids = np.array([11, 12, 13])
    classes = np.array([ObjectClass.VEHICLE, ObjectClass.PEDESTRIAN, ObjectClass.CYCLIST])
    position = np.array([[40.0, 5.0], [20.0, -8.0], [-10.0, 30.0]])  # (N, 2) world [m]
    velocity = np.array([[-8.0, 0.0], [0.0, 1.2], [3.0, 3.0]])  # (N, 2) [m/s]
    heading = np.arctan2(velocity[:, 1], velocity[:, 0])
    return ids, classes, position, velocity, heading


def test_world_tracks_arrive_as_tokens_at_the_truth():
    ids, classes, position, velocity, heading = scene()
    writer = SdsmWriter(SdsmConfig(content="vehicle"), ORIGIN, (0.0, 0.0, 5.0), b"RSU0")
    ch = Channel(ChannelConfig(default=LinkConfig(latency_s=0.1, jitter_s=0.0, loss="none")),
                 np.random.default_rng(0))
    now = 4.0
    objs = writer.objects_from_world(
        now, ids, classes, position, velocity, heading, length=[4.5, 0.5, 1.8], width=[1.8, 0.5, 0.6],
        height=[1.5, 1.7, 1.7], measured_s=now - 0.05, pos_sigma_m=0.3, speed_sigma_mps=0.5,
        heading_sigma_rad=0.05, class_confidence=[0.95, 0.8, 0.7])
    assert [round(o.time_offset_s, 6) for o in objs] == [-0.05] * 3
    ego_xy = (5.0, 0.0)
    result = ch.send(now, "rsu_0", writer.packer(now, objs), (0.0, 0.0), {"ego_0": ego_xy})
    assert result.status == "sent" and result.items == (0, 1, 2)
    assert ch.deliver(now + 0.05, "ego_0") == []
    (d,) = ch.deliver(now + 0.5, "ego_0")
    msg = decode_sdsm(d.frame)
    ego = Pose(ego_xy[0], ego_xy[1], math.pi)  # facing west
    t = object_tokens([msg], ego, ORIGIN, d.arrival_s, TokenConfig(max_tokens=8), writer.epoch)
    assert t.mask.sum() == 3
    age = d.arrival_s - (now - 0.05)  # 0.15 s
    for row, key in zip(t.tokens, t.keys):
        i = list(ids).index(key[1])
        truth = position[i] + velocity[i] * age - np.array(ego_xy)
        expected = (-truth[0], -truth[1])  # world -> ego frame facing west
        np.testing.assert_allclose(row[:2], expected, atol=0.1)
        np.testing.assert_allclose(row[8:10], -velocity[i], atol=0.05)
    classes_seen = {k[1]: tuple(r[10:]) for r, k in zip(t.tokens, t.keys)}
    assert classes_seen == {11: (1.0, 0.0, 0.0), 12: (0.0, 1.0, 0.0), 13: (0.0, 0.0, 1.0)}


def test_stale_tracks_are_an_error_naming_the_object():
    ids, classes, position, velocity, heading = scene()
    writer = SdsmWriter(SdsmConfig(), ORIGIN, (0.0, 0.0), b"RSU0")
    objs = writer.objects_from_world(10.0, ids, classes, position, velocity, heading, [1, 1, 1],
                                     [1, 1, 1], [1, 1, 1], measured_s=[9.9, 7.0, 9.9])
    with pytest.raises(V2XValueError, match=r"^objects\[1\]\.detObjCommon\.measurementTime=-3 s out of "):
        writer.packer(10.0, objs)
