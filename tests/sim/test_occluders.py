"""Static occluders block sight lines and are solid."""

from __future__ import annotations

import numpy as np
import pytest

from coopdrive.config import ConfigError
from coopdrive.sensors.config import RsuSensorConfig
from coopdrive.sensors.rsu import RsuSensor
from coopdrive.sim.config import OccluderConfig
from coopdrive.sim.occluders import place_occluders
from coopdrive.geometry import convex_overlap, polygon_edges, segments_intersect
from coopdrive.sim.truth import ObjectClass, Snapshot
from coopdrive.sim.world import World

from sim_helpers import CORNER_BUILDINGS, quiet


def _one(xy, heading=0.0, length=5.0, width=2.0, height=1.5) -> Snapshot:
    return Snapshot(0.0, np.array([7]), np.array([ObjectClass.VEHICLE], dtype=np.int8), np.array([xy], dtype=float),
                    np.array([heading]), np.zeros((1, 2)), np.array([length]), np.array([width]), np.array([height]), ())


def test_mirrors_jitter_and_orientation():
    occ = place_occluders(CORNER_BUILDINGS, None)
    assert len(occ) == 4 and {tuple(np.sign(o.polygon.mean(axis=0))) for o in occ} == {(1, 1), (-1, 1), (-1, -1), (1, -1)}
    for o in occ:  # counter-clockwise, as the Occluder contract says
        x, y = o.polygon[:, 0], o.polygon[:, 1]
        assert np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0
    truck = (OccluderConfig(kind="parked_truck", center=(-9.0, -5.25), size=(10.0, 2.5), height_m=3.5, jitter_m=1.5),)
    a = place_occluders(truck, np.random.default_rng(3))[0].polygon
    b = place_occluders(truck, np.random.default_rng(3))[0].polygon
    c = place_occluders(truck, np.random.default_rng(4))[0].polygon
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.allclose((a - c)[:, 1], 0.0)  # shifted along its heading (east) only


def test_bad_occluders_are_config_errors():
    with pytest.raises(ConfigError, match="not convex"):
        place_occluders((OccluderConfig(polygon=((0, 0), (4, 0), (1, 1), (0, 4))),), None)
    on_road = (OccluderConfig(kind="wall", center=(2.0, -40.0), size=(2.0, 2.0), height_m=2.0),)
    with pytest.raises(ConfigError, match=r"occluder 0 \(wall\) stands on lane"):
        World(quiet(occluders=on_road))


def test_buildings_block_sight_lines():
    world = World(quiet(occluders=CORNER_BUILDINGS))
    world.reset(0)
    ego = world.egos[0].world_xy  # 50 m up the south arm
    hidden, seen = np.array([[40.0, 2.0]]), np.array([[2.0, 30.0]])  # on the east arm / straight ahead
    starts, ends, _ = polygon_edges([o.polygon for o in world.occluders])
    assert segments_intersect(ego[None], hidden, starts, ends).any()
    assert not segments_intersect(ego[None], seen, starts, ends).any()
    # the sensors' line-of-sight model agrees: a sensor at the ego cannot see behind the corner
    at_ego = RsuSensor(RsuSensorConfig.perfect(position_m=tuple(ego), mount_height_m=1.5, fov_deg=360.0), world.occluders)
    assert at_ego.visible(_one(hidden[0]))[0] == False  # noqa: E712 - numpy bool
    assert at_ego.visible(_one(seen[0]))[0] == True  # noqa: E712


def test_buildings_are_solid():
    world = World(quiet(occluders=CORNER_BUILDINGS))
    world.reset(0)
    corners = [o.polygon for o in world.occluders]
    for _ in range(12):  # full throttle, steering right, into the south-east building
        world.step(controls=[(-0.35, 3.0)])
        snap = world.snapshot()
        box = snap.corners()[0]
        for poly in corners:  # the ego box never enters a building: it stops where it touched
            assert not convex_overlap(box[None], poly[None])[0]
    status = world.ego_status(0)
    assert status.crashed and status.hit == "occluder"
    assert world.egos[0].speed == 0.0
