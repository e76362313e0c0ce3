"""Sight lines from one origin (SightWalls, blocked_sight_lines) against the general
segment test they replace and against the dense (every ray x every wall) test the
sector prefilter replaced: the same answers bit for bit, on seeded scenes and on the
prefilter's edge cases (rays ending on a wall, grazing a wall's end, walls behind the
sensor, through it or across the bearings' branch cut, rays of length 0)."""

import numpy as np
import pytest

from coopdrive.geometry import EPS, segment_hits
from coopdrive.sensors.config import RsuSensorConfig
from coopdrive.sensors.line_of_sight import (SHORT_OF_TARGET, TARGET_POINT_HEIGHT_FRAC, SightWalls, Walls,
                                             _candidate_pairs, blocked_sight_lines, occluder_walls, sample_points,
                                             vehicle_walls, visible_fraction)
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


def _dense_hits(origin, origin_height, ends, end_height, ray_owner, walls):
    """(R, E) bool: blocked_sight_lines before its sector prefilter, every ray against
    every wall, per pair (the branch point's code, with .any(axis=1) left to the caller)."""
    ex, ey, qx, qy, q_cross_e, height, owner = walls.terms[:7]
    d = np.asarray(ends, dtype=np.float64) - np.asarray(origin, dtype=np.float64)
    dx, dy = d[:, :1], d[:, 1:]
    denom = dx * ey - dy * ex
    denom = np.where(np.abs(denom) > EPS, denom, np.nan)
    t = q_cross_e / denom
    u = (qx * dy - qy * dx) / denom
    rise = np.asarray(end_height, dtype=np.float64)[:, None] - origin_height
    blocked = (t >= 0.0) & (t < SHORT_OF_TARGET) & (u >= 0.0) & (u <= 1.0)
    blocked &= origin_height + t * rise < height
    blocked &= owner != np.asarray(ray_owner, dtype=np.float64)[:, None]
    return blocked


def _assert_as_dense(origin, origin_height, ends, end_height, ray_owner, walls):
    """blocked_sight_lines equals the dense test, and every pair the dense test calls
    blocked is among the prefilter's candidates (the stronger, per-pair guarantee)."""
    origin = np.asarray(origin, dtype=np.float64)
    sight = SightWalls.seen_from(walls, origin)
    hits = _dense_hits(origin, origin_height, ends, end_height, ray_owner, sight)
    got = blocked_sight_lines(origin, origin_height, ends, end_height, ray_owner, sight)
    np.testing.assert_array_equal(got, hits.any(axis=1))
    ray, wall = _candidate_pairs(np.asarray(ends, dtype=np.float64) - origin, sight)
    candidate = np.zeros_like(hits)
    candidate[ray, wall] = True
    assert not (hits & ~candidate).any()
    return got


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


def _static(start, end, height=5.0):
    start, end = np.atleast_2d(np.asarray(start, dtype=np.float64)), np.atleast_2d(np.asarray(end, dtype=np.float64))
    return Walls(start, end, np.full(len(start), height), np.full(len(start), -1, dtype=np.int64))


def test_prefilter_keeps_rays_ending_on_through_or_short_of_a_wall():
    walls = _static([[10.0, -5.0], [-10.0, -5.0], [3.0, 3.0]], [[10.0, 5.0], [-10.0, 5.0], [3.0, 3.0]])
    ends = np.array([[10.0, 0.0], [10.0, 5.0], [10.0, -5.0], [20.0, 10.0], [20.0, -10.0], [20.0, 10.0 + 1e-9],
                     [9.999999, 0.0], [-20.0, 0.0], [0.0, 0.0], [3.0, 3.0], [6.0, 6.0]])
    got = _assert_as_dense(np.zeros(2), 1.5, ends, np.ones(len(ends)), np.arange(len(ends)), walls)
    # ending on the wall and on its end points (its own surface, t = 1); through its end
    # points (grazing, a crossing at u = 1 and u = 0); a hair past its top end (clear);
    # short of it; behind the sensor through the wall at x = -10; length 0; ending on
    # and passing through a wall of length 0 (parallel to everything: never blocks)
    assert got.tolist() == [False, False, False, True, True, False, False, True, False, False, False]


def test_prefilter_walls_through_the_sensor_and_across_the_branch_cut():
    walls = _static([[-1.0, 0.0], [0.0, 0.0], [5.0, 0.0], [-20.0, -3.0], [-20.0, 0.0]],
                    [[1.0, 0.0], [0.0, 4.0], [9.0, 0.0], [-20.0, 3.0], [-20.0, 1.0]])
    # the bearings' branch cut at pi runs along -x: rays just above and below it, on it
    # (+pi and -pi: -0.0 in y) and beyond the far wall; rays along the walls' lines
    ends = np.array([[-30.0, 1e-12], [-30.0, -1e-12], [-30.0, 0.0], [-30.0, -0.0], [-30.0, 2.9], [-30.0, -2.9],
                     [8.0, 0.0], [12.0, 0.0], [0.0, 6.0], [2.0, 3.0], [-5.0, -5.0], [1.0, -1e-15]])
    _assert_as_dense(np.zeros(2), 0.5, ends, np.ones(len(ends)), np.arange(len(ends)), walls)


@pytest.mark.parametrize("seed", range(8))
def test_prefilter_grazing_rays_at_wall_ends_equal_the_dense_test(seed):
    """Rays aimed at walls' end points, turned by 0 to 1e-5 rad and stretched by 1 +- 1e-9:
    the pairs the sector bounds and its margin decide, at every scale and distance."""
    rng = np.random.default_rng(seed)
    scale = 10.0 ** rng.uniform(-1, 3)
    n = 40
    start = rng.uniform(-1, 1, (n, 2)) * scale
    end = start + rng.normal(0, 1, (n, 2)) * scale * 10.0 ** rng.uniform(-6, 0, (n, 1))
    end[:4] = start[:4]  # walls of length 0
    end[4:8] = start[4:8] * rng.uniform(1.5, 3.0, (4, 1))  # walls on a line through the origin
    walls = _static(start, end, 3.0)
    tips = np.concatenate([start, end])
    turn = np.concatenate([[0.0], 10.0 ** rng.uniform(-16, -5, 200)]) * rng.choice([-1, 1], 201)
    angle = np.arctan2(tips[:, 1], tips[:, 0])[:, None] + turn[None, rng.integers(0, 201, 6)]
    reach = np.hypot(tips[:, 0], tips[:, 1])[:, None] * rng.choice([0.5, 1.0 - 1e-9, 1.0, 1.0 + 1e-9, 2.0], (1, 6))
    ends = np.stack([reach * np.cos(angle), reach * np.sin(angle)], axis=-1).reshape(-1, 2)
    ends = np.concatenate([ends, tips, np.zeros((3, 2))])
    end_height = rng.uniform(0.0, 6.0, len(ends))
    got = _assert_as_dense(np.zeros(2), 2.0, ends, end_height, np.arange(len(ends)), walls)
    assert got.any() and not got.all()
    # and from an origin off zero, where the wall terms round differently
    origin = rng.uniform(-1, 1, 2) * scale
    _assert_as_dense(origin, 2.0, ends + origin, end_height, np.arange(len(ends)),
                     Walls(walls.start + origin, walls.end + origin, walls.height, walls.owner))


def test_prefilter_rays_of_nan_or_length_0_never_block_and_keep_the_order():
    walls = _static([[5.0, -1.0], [-5.0, -1.0]], [[5.0, 1.0], [-5.0, 1.0]])
    ends = np.array([[10.0, 0.0], [np.nan, 0.0], [0.0, 0.0], [-10.0, 0.0], [np.nan, np.nan], [10.0, 0.5]])
    got = _assert_as_dense(np.zeros(2), 1.0, ends, np.ones(len(ends)), np.arange(len(ends)), walls)
    assert got.tolist() == [True, False, False, True, False, True]


@pytest.mark.parametrize("seed", range(4))
def test_prefilter_on_street_scenes_equals_the_dense_test(seed, scene):
    rng = np.random.default_rng(100 + seed)
    snap = _street(rng, 30)
    walls = Walls.concat(occluder_walls(_buildings(scene)), vehicle_walls(snap))
    rows = np.arange(len(snap))
    for origin in (rng.uniform(-20.0, 20.0, 2), snap.corners()[0, 0], snap.position[1]):  # on a box corner, in a box
        _assert_as_dense(origin, float(rng.uniform(1.0, 8.0)), sample_points(snap).reshape(-1, 2),
                         np.repeat(TARGET_POINT_HEIGHT_FRAC * snap.height, 5), np.repeat(rows, 5), walls)
