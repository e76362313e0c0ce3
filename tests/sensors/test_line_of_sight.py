"""Sight lines from one origin (SightWalls, blocked_sight_lines) against the general
segment test they replace: the same answers bit for bit, on seeded scenes."""

import numpy as np
import pytest

from coopdrive.geometry import segment_hits
from coopdrive.sensors.config import RsuSensorConfig
from coopdrive.sensors.line_of_sight import (TARGET_POINT_HEIGHT_FRAC, SightWalls, Walls, blocked_sight_lines,
                                             occluder_walls, sample_points, vehicle_walls, visible_fraction)
from coopdrive.sensors.rsu import RsuSensor
from coopdrive.sim.truth import ObjectClass, Snapshot


def _visible_fraction_reference(origin, origin_height, points, point_height, walls):
    """visible_fraction as first written: segment_hits for every (ray, wall) pair."""
    n, k = points.shape[:2]
    if n == 0:
        return np.zeros(0)
    if len(walls) == 0:
        return np.ones(n)
    ends = points.reshape(-1, 2)
    t = segment_hits(np.broadcast_to(origin, ends.shape), ends, walls.start, walls.end)
    ray_height = origin_height + t * (np.repeat(point_height, k)[:, None] - origin_height)
    own = walls.owner[None, :] == np.repeat(np.arange(n), k)[:, None]
    blocked = (t < 1.0 - 1e-9) & (ray_height < walls.height[None, :]) & ~own
    return 1.0 - blocked.any(axis=1).reshape(n, k).mean(axis=1)


def _rsu_visible_fraction_reference(sensor, snap):
    """RsuSensor.visible_fraction as first written, from the public pieces."""
    frac = np.zeros(len(snap))
    rows = np.flatnonzero(sensor.in_coverage(snap))
    if len(rows):
        walls = sensor.walls(snap)
        remap = np.full(len(snap) + 1, -1, dtype=np.int64)
        remap[rows] = np.arange(len(rows))
        walls = Walls(walls.start, walls.end, walls.height, remap[walls.owner])
        frac[rows] = _visible_fraction_reference(sensor.origin, sensor.config.mount_height_m,
                                                 sample_points(snap)[rows],
                                                 TARGET_POINT_HEIGHT_FRAC * snap.height[rows], walls)
    return frac


def _street(rng, n):
    """n road users scattered around a crossing: cars, a few buses, pedestrians, cyclists."""
    classes = rng.choice([ObjectClass.VEHICLE, ObjectClass.PEDESTRIAN, ObjectClass.CYCLIST], n, p=[0.6, 0.25, 0.15])
    size = np.where((classes == ObjectClass.VEHICLE)[:, None], [4.5, 1.9, 1.5], [0.6, 0.6, 1.7])
    size[rng.random(n) < 0.15] = [12.0, 2.5, 3.4]
    return Snapshot(0.0, np.arange(n, dtype=np.int64), classes.astype(np.int8), rng.uniform(-60.0, 60.0, (n, 2)),
                    rng.uniform(-np.pi, np.pi, n), np.zeros((n, 2)), size[:, 0].copy(), size[:, 1].copy(),
                    size[:, 2].copy(), ())


def _buildings(scene):
    return [scene.building(-30, -30, -10, -10, height=12.0), scene.building(10, 10, 25, 40, height=2.0),
            scene.building(-40, 15, -20, 20, height=5.0, kind="wall")]


@pytest.mark.parametrize("seed", range(6))
def test_visible_fraction_equals_the_segment_hits_reference(seed, scene):
    rng = np.random.default_rng(seed)
    snap = _street(rng, int(rng.integers(0, 30)))
    walls = Walls.concat(occluder_walls(_buildings(scene)), vehicle_walls(snap))
    origin, height = rng.uniform(-20.0, 20.0, 2), float(rng.uniform(1.0, 8.0))
    points, point_height = sample_points(snap), TARGET_POINT_HEIGHT_FRAC * snap.height
    got = visible_fraction(origin, height, points, point_height, walls)
    np.testing.assert_array_equal(got, _visible_fraction_reference(origin, height, points, point_height, walls))


def test_sight_lines_ending_on_a_wall_parallel_to_it_or_without_walls():
    walls = Walls(np.array([[10.0, -5.0], [0.0, 2.0]]), np.array([[10.0, 5.0], [20.0, 2.0]]),
                  np.array([5.0, 5.0]), np.array([-1, -1]))
    sight = SightWalls.seen_from(walls, np.zeros(2))
    ends = np.array([[10.0, 0.0], [20.0, 0.0], [5.0, 0.0], [30.0, 4.0], [5.0, 2.0]])
    blocked = blocked_sight_lines(np.zeros(2), 1.5, ends, np.full(5, 1.0), np.arange(5), sight)
    # ending on the wall (t = 1): it is the target's own surface; past it: blocked; short of
    # it (and parallel to the wall along y = 2): clear; past both; ending on the y = 2 wall
    assert blocked.tolist() == [False, True, False, True, False]
    none = SightWalls.seen_from(occluder_walls(()), np.zeros(2))
    assert blocked_sight_lines(np.zeros(2), 1.5, ends, np.ones(5), np.arange(5), none).tolist() == [False] * 5
    assert blocked_sight_lines(np.zeros(2), 1.5, np.zeros((0, 2)), np.zeros(0), np.zeros(0), sight).shape == (0,)


def test_walls_seen_from_boxes_are_the_vehicle_walls_seen_from_the_origin():
    snap = _street(np.random.default_rng(9), 12)
    rows = np.flatnonzero(snap.classes == ObjectClass.VEHICLE)
    origin = np.array([3.0, -4.0])
    direct = SightWalls.of_boxes(snap.corners()[rows], snap.height[rows], rows, origin)
    np.testing.assert_array_equal(direct.terms, SightWalls.seen_from(vehicle_walls(snap), origin).terms)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("fov_deg, range_m, vehicles_occlude", [(360.0, 100.0, True), (90.0, 40.0, True),
                                                                (120.0, 60.0, False)])
def test_rsu_visible_fraction_equals_the_reference(seed, fov_deg, range_m, vehicles_occlude, scene):
    rng = np.random.default_rng(seed)
    snap = _street(rng, int(rng.integers(0, 30)))
    config = RsuSensorConfig(position_m=(-5.0, -5.0), facing_deg=30.0, fov_deg=fov_deg, range_m=range_m,
                             vehicles_occlude=vehicles_occlude, occluding_vehicle_min_height_m=1.0 + seed % 3)
    sensor = RsuSensor(config, _buildings(scene))
    expected = _rsu_visible_fraction_reference(sensor, snap)
    np.testing.assert_array_equal(sensor.visible_fraction(snap), expected)
    if len(snap) > 10:  # the scenes exercise coverage, occlusion and clear sight alike
        assert (expected == 0).any() and (expected == 1).any()


def test_rsu_targets_exactly_at_the_range_limit_are_covered(scene):
    snap = scene.snapshot([scene.car(80.0, 0.0), scene.car(80.0 + 1e-9, 0.0)])
    sensor = RsuSensor(RsuSensorConfig.perfect(position_m=(0.0, 0.0), facing_deg=0.0, fov_deg=90.0, range_m=80.0))
    assert sensor.in_coverage(snap).tolist() == [True, False]
    np.testing.assert_array_equal(sensor.visible_fraction(snap), _rsu_visible_fraction_reference(sensor, snap))


def test_rsu_scan_draws_the_documented_sequence(scene):
    """sense() draws, per scan: 9 per-row arrays, the false-alarm count (and its boxes),
    then the shuffle; a copy of the generator advanced the same way ends in the same state."""
    snap = scene.snapshot([scene.car(10.0 + 7 * i, 2.0 * i - 6) for i in range(6)])
    sensor = RsuSensor(RsuSensorConfig(position_m=(0.0, 0.0), facing_deg=0.0, fov_deg=120.0,
                                       false_alarms_per_scan=0.0))
    rng, copy = np.random.default_rng(5), np.random.default_rng(5)
    detections = sensor.sense(snap, rng)
    n = len(snap)
    copy.random(n), copy.standard_normal((n, 2)), copy.standard_normal(n), copy.random(n)
    copy.standard_normal((n, 2)), copy.standard_normal((n, 3)), copy.standard_normal(n), copy.random(n)
    copy.integers(0, 2, size=n)
    assert copy.poisson(0.0) == 0
    copy.permutation(len(detections))
    assert rng.bit_generator.state == copy.bit_generator.state
