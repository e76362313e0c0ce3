"""The RSU noise model's stacked form against the one-quantity-at-a-time model it
replaced (written out here as the reference): same random stream, same bits."""

import numpy as np
import pytest

from coopdrive.geometry import unit, wrap_angle
from coopdrive.sensors.config import RsuSensorConfig
from coopdrive.sensors.rsu import (DETECTED_CLASSES, FALSE_ALARM_CLASS_WEIGHTS, FALSE_ALARM_SPEED_SIGMA_MPS,
                                   MIN_SCORE, MIN_SIZE_M, TYPICAL_SIZE_M, RsuSensor)
from coopdrive.sim.truth import ObjectClass

FIELDS = ("position", "heading", "velocity", "length", "width", "height", "classes", "score", "truth_id")


def reference_sense(sensor: RsuSensor, snapshot, rng):
    """The noise model as it was first written: one draw call per quantity, one gather
    per quantity, Generator.choice for the false alarms' classes; returns the fields."""
    c = sensor.config
    n = len(snapshot)
    ranges = sensor.ranges(snapshot)
    p = sensor.detection_probability(snapshot)
    u_detect = rng.random(n)
    noise_pos = rng.standard_normal((n, 2))
    noise_head = rng.standard_normal(n)
    u_flip = rng.random(n)
    noise_vel = rng.standard_normal((n, 2))
    noise_size = rng.standard_normal((n, 3))
    noise_score = rng.standard_normal(n)
    u_confuse = rng.random(n)
    confuse_pick = rng.integers(0, 2, size=n)
    rows = np.flatnonzero(u_detect < p)
    k = int(rng.poisson(c.false_alarms_per_scan))
    false = None
    if k:
        r = c.range_m * np.sqrt(rng.random(k))
        half = np.pi if c.fov_deg >= 360.0 else sensor.half_fov_rad
        bearing = sensor.facing_rad + (rng.random(k) * 2.0 - 1.0) * half
        kind = rng.choice(len(DETECTED_CLASSES), size=k, p=FALSE_ALARM_CLASS_WEIGHTS)
        fsize = TYPICAL_SIZE_M[kind] * (1.0 + 0.1 * rng.standard_normal((k, 3)))
        false = dict(position=sensor.origin + r[:, None] * unit(bearing),
                     heading=wrap_angle(rng.random(k) * 2.0 * np.pi),
                     velocity=rng.standard_normal((k, 2)) * FALSE_ALARM_SPEED_SIGMA_MPS,
                     length=np.maximum(fsize[:, 0], MIN_SIZE_M), width=np.maximum(fsize[:, 1], MIN_SIZE_M),
                     height=np.maximum(fsize[:, 2], MIN_SIZE_M), classes=DETECTED_CLASSES[kind],
                     score=np.clip(rng.random(k) * c.false_alarm_score_max, MIN_SCORE, 1.0),
                     truth_id=np.full(k, -1, dtype=np.int64))
    order = rng.permutation(len(rows) + k)
    grow = 1.0 + c.noise_growth_per_100m * ranges[rows] / 100.0
    heading = snapshot.heading[rows]
    cos = np.cos(np.array([heading, heading + np.pi / 2]))
    sin = np.sin(np.array([heading, heading + np.pi / 2]))
    noise_long = noise_pos[rows, 0] * c.position_sigma_long_m
    noise_lat = noise_pos[rows, 1] * c.position_sigma_lat_m
    position = np.stack([(noise_long * cos[0] + noise_lat * cos[1]) * grow,
                         (noise_long * sin[0] + noise_lat * sin[1]) * grow], axis=1) + snapshot.position[rows]
    det_heading = heading + noise_head[rows] * c.heading_sigma_rad * grow
    det_heading = wrap_angle(det_heading + np.where(u_flip[rows] < c.heading_flip_prob, np.pi, 0.0))
    size = np.stack([snapshot.length[rows], snapshot.width[rows], snapshot.height[rows]], axis=1)
    size = np.maximum(size * (1.0 + noise_size[rows] * c.size_sigma_frac * grow[:, None]), MIN_SIZE_M)
    classes = snapshot.classes[rows].astype(np.int8)
    pick = confuse_pick[rows]
    for i in np.flatnonzero(u_confuse[rows] < c.class_confusion_prob):
        others = DETECTED_CLASSES[DETECTED_CLASSES != classes[i]]
        classes[i] = others[pick[i] % len(others)]
    true = dict(position=position, heading=det_heading,
                velocity=snapshot.velocity[rows] + noise_vel[rows] * c.velocity_sigma_mps,
                length=size[:, 0], width=size[:, 1], height=size[:, 2], classes=classes,
                score=np.minimum(np.maximum(p[rows] + noise_score[rows] * c.score_sigma, MIN_SCORE), 1.0),
                truth_id=snapshot.ids[rows].astype(np.int64))
    if false is not None:
        true = {f: np.concatenate([true[f], false[f]]) for f in FIELDS}
    return {f: true[f][order] for f in FIELDS}


def random_scene(scene, rng, n):
    classes = [ObjectClass.VEHICLE, ObjectClass.PEDESTRIAN, ObjectClass.CYCLIST, ObjectClass.ANIMAL,
               ObjectClass.UNKNOWN]
    rows = []
    for _ in range(n):
        cls = classes[int(rng.integers(0, len(classes)))]
        size = tuple(rng.uniform(0.02, 5.0, 3))  # some below MIN_SIZE_M
        rows.append((*rng.uniform(-90, 90, 2), rng.uniform(-4, 4), cls, size, tuple(rng.normal(0, 5, 2))))
    return scene.snapshot(rows)


@pytest.mark.parametrize("config", [
    RsuSensorConfig(),
    # every branch often: flips, confusions (of every class, animal and unknown included),
    # several false alarms, a narrow field of view, scores that clip at both ends
    RsuSensorConfig(fov_deg=120.0, heading_flip_prob=0.3, class_confusion_prob=0.5, false_alarms_per_scan=3.0,
                    size_sigma_frac=0.29, score_sigma=0.5),
    RsuSensorConfig.perfect(),
])
def test_stacked_noise_model_equals_the_reference_bit_for_bit(scene, config):
    sensor = RsuSensor(config, [scene.building(30, 30, 50, 50)])
    for seed in range(40):
        snap = random_scene(scene, np.random.default_rng(1000 + seed), seed % 13)
        rng_new, rng_ref = np.random.default_rng(seed), np.random.default_rng(seed)
        got, want = sensor.sense(snap, rng_new), reference_sense(sensor, snap, rng_ref)
        for f in FIELDS:
            a, b = getattr(got, f), want[f]
            assert a.dtype == b.dtype and a.shape == b.shape, f
            np.testing.assert_array_equal(a, b, err_msg=f"seed {seed} field {f}")
        assert rng_new.bit_generator.state == rng_ref.bit_generator.state  # the same draws, no more
        # the next scan continues the same stream (integers' buffered 32-bit half included)
        assert rng_new.random() == rng_ref.random()


@pytest.mark.parametrize("n", [0, 1, 2, 7, 30])
def test_one_draw_call_continues_the_stream_of_several(n):
    """What sense relies on: Generator doubles and normals carry nothing between calls."""
    a, b = np.random.default_rng(n), np.random.default_rng(n)
    a.integers(0, 2, size=3)  # leave a buffered 32-bit half in both, as a previous scan can
    b.integers(0, 2, size=3)
    parts = [a.standard_normal((n, 2)), a.standard_normal(n), a.random(n), a.standard_normal((n, 2)),
             a.standard_normal((n, 3)), a.standard_normal(n)]
    one = np.empty(10 * n)
    b.standard_normal(out=one[:3 * n])
    b.random(out=one[3 * n:4 * n])
    b.standard_normal(out=one[4 * n:])
    np.testing.assert_array_equal(np.concatenate([x.ravel() for x in parts]), one)
    assert a.bit_generator.state == b.bit_generator.state
    assert np.array_equal(a.integers(0, 2, size=5), b.integers(0, 2, size=5))
