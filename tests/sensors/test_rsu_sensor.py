"""The RSU sensor on constructed scenes: coverage, line of sight, noise, false alarms."""

import numpy as np
import pytest

from coopdrive.sensors.config import RsuSensorConfig
from coopdrive.sensors.rsu import RsuSensor
from coopdrive.sim.truth import ObjectClass

PERFECT = RsuSensorConfig.perfect(position_m=(0.0, 0.0), facing_deg=0.0, fov_deg=90.0, range_m=80.0)


def test_coverage_fov_and_range(scene):
    snap = scene.snapshot([scene.car(30, 0), scene.car(30, 40), scene.car(90, 0), scene.car(-20, 0)])
    np.testing.assert_array_equal(RsuSensor(PERFECT).in_coverage(snap), [True, False, False, False])


def test_building_blocks_and_a_low_wall_does_not(scene):
    snap = scene.snapshot([scene.car(40, 0), scene.car(40, 20)])
    tall = RsuSensor(PERFECT, [scene.building(20, -5, 25, 5, height=20.0)])
    np.testing.assert_array_equal(tall.visible(snap), [False, True])
    low = RsuSensor(PERFECT, [scene.building(20, -5, 25, 5, height=1.0)])  # 6 m mount sees over it
    np.testing.assert_array_equal(low.visible(snap), [True, True])
    ignored = RsuSensor(RsuSensorConfig.perfect(fov_deg=90, occluders_block=False), [scene.building(20, -5, 25, 5)])
    assert ignored.visible(snap).all()


def test_partial_occlusion_gives_a_fraction(scene):
    snap = scene.snapshot([scene.car(40, 0, np.pi / 2)])  # broadside-on, 4.5 m along y
    half = RsuSensor(PERFECT, [scene.building(20, -10, 22, 0.0)])  # hides the southern half
    frac = half.visible_fraction(snap)[0]
    assert 0.0 < frac < 1.0


def test_tall_vehicle_occludes_when_configured(scene):
    bus = scene.car(20, 0, size=(12.0, 2.5, 3.5))
    target = scene.car(32, 0)
    low_mount = dict(mount_height_m=2.0, fov_deg=90.0)
    snap = scene.snapshot([bus, target])
    on = RsuSensor(RsuSensorConfig.perfect(**low_mount))
    off = RsuSensor(RsuSensorConfig.perfect(vehicles_occlude=False, **low_mount))
    only_taller = RsuSensor(RsuSensorConfig.perfect(occluding_vehicle_min_height_m=4.0, **low_mount))
    assert on.visible(snap).tolist() == [True, False]
    assert off.visible(snap).tolist() == [True, True]
    assert only_taller.visible(snap).tolist() == [True, True]


def test_perfect_sensor_reports_truth_exactly(scene):
    snap = scene.snapshot([scene.car(30, 5, 0.3, (3.0, 1.0)), scene.car(50, -10, -1.0, (0.0, -4.0))])
    d = RsuSensor(PERFECT).sense(snap, np.random.default_rng(0))
    order = np.argsort(d.truth_id)
    np.testing.assert_array_equal(d.truth_id[order], snap.ids)
    np.testing.assert_allclose(d.position[order], snap.position)
    np.testing.assert_allclose(d.heading[order], snap.heading)
    np.testing.assert_allclose(d.velocity[order], snap.velocity)
    np.testing.assert_allclose(d.length[order], snap.length)


def test_same_seed_same_detections_bit_for_bit(scene):
    snap = scene.snapshot([scene.car(10 + 8 * i, 3 * i - 10) for i in range(8)])
    sensor = RsuSensor(RsuSensorConfig(fov_deg=120.0, false_alarms_per_scan=2.0))
    a = sensor.sense(snap, np.random.default_rng(7))
    b = sensor.sense(snap, np.random.default_rng(7))
    for field in ("position", "heading", "velocity", "length", "classes", "score", "truth_id"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    c = sensor.sense(snap, np.random.default_rng(8))
    assert not np.array_equal(np.sort(a.position[:, 0]), np.sort(c.position[:, 0]))


def test_noise_matches_the_configured_sigmas(scene):
    # one car 50 m away heading north: along-heading error is north, across is east
    cfg = RsuSensorConfig(fov_deg=90.0, false_alarms_per_scan=0.0, heading_flip_prob=0.0, class_confusion_prob=0.0)
    snap = scene.snapshot([scene.car(50, 0, np.pi / 2)])
    sensor = RsuSensor(cfg)
    rng = np.random.default_rng(1)
    errs = np.concatenate([sensor.sense(snap, rng).position - snap.position for _ in range(3000)])
    grow = 1.0 + cfg.noise_growth_per_100m * 0.5
    assert errs[:, 1].std() == pytest.approx(cfg.position_sigma_long_m * grow, rel=0.08)
    assert errs[:, 0].std() == pytest.approx(cfg.position_sigma_lat_m * grow, rel=0.08)
    assert len(errs) / 3000 == pytest.approx(sensor.detection_probability(snap)[0], abs=0.03)


def test_detection_probability_falls_with_range(scene):
    snap = scene.snapshot([scene.car(r, 0) for r in (10, 60, 90, 99)])
    p = RsuSensor(RsuSensorConfig(fov_deg=90.0, vehicles_occlude=False)).detection_probability(snap)
    assert np.all(np.diff(p) < 0) and p[0] > 0.95 and p[-1] < 0.5


def test_false_alarm_rate_and_class_confusion(scene):
    cfg = RsuSensorConfig(fov_deg=90.0, false_alarms_per_scan=1.5, class_confusion_prob=0.2)
    sensor = RsuSensor(cfg)
    rng = np.random.default_rng(3)
    snap = scene.snapshot([scene.car(20, 0)])
    n_false, n_true, n_wrong = 0, 0, 0
    for _ in range(2000):
        d = sensor.sense(snap, rng)
        fa = d.truth_id < 0
        n_false += int(fa.sum())
        n_true += int((~fa).sum())
        n_wrong += int((d.classes[~fa] != ObjectClass.VEHICLE).sum())
        assert np.all(sensor.in_coverage(scene.snapshot([scene.car(x, y) for x, y in d.position[fa]])))
    assert n_false / 2000 == pytest.approx(1.5, rel=0.06)
    assert n_wrong / n_true == pytest.approx(0.2, abs=0.03)


def test_empty_snapshot(scene):
    snap = scene.snapshot([])
    d = RsuSensor(RsuSensorConfig(false_alarms_per_scan=0.0)).sense(snap, np.random.default_rng(0))
    assert len(d) == 0 and d.position.shape == (0, 2)
