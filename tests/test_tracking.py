"""The RSU tracker on seeded constructed scenes, fed by the RSU sensor model."""

import numpy as np
import pytest

from coopdrive.geometry import wrap_angle
from coopdrive.sensors.config import RsuSensorConfig, TrackerConfig
from coopdrive.sensors.rsu import Detections, RsuSensor
from coopdrive.sim.truth import ObjectClass, Occluder, Snapshot
from coopdrive.tracking import Tracker, TrackStatus

DT = 0.1  # scan period [s]


def cars(t, start, velocity, yaw_rate=None):
    """Cars at ``start + velocity * t`` (straight) or on circles when yaw_rate is given."""
    start, velocity = np.asarray(start, float), np.asarray(velocity, float)
    n = len(start)
    if yaw_rate is None:
        pos, vel = start + velocity * t, velocity
    else:
        w = np.asarray(yaw_rate, float)
        speed, h0 = np.hypot(*velocity.T), np.arctan2(velocity[:, 1], velocity[:, 0])
        h = h0 + w * t
        centre = start + (speed / w)[:, None] * np.stack([-np.sin(h0), np.cos(h0)], 1)
        pos = centre + (speed / w)[:, None] * np.stack([np.sin(h), -np.cos(h)], 1)
        vel = speed[:, None] * np.stack([np.cos(h), np.sin(h)], 1)
    return Snapshot(t, np.arange(100, 100 + n, dtype=np.int64), np.zeros(n, np.int8), pos,
                    np.arctan2(vel[:, 1], vel[:, 0]), vel, np.full(n, 4.5), np.full(n, 1.9),
                    np.full(n, 1.5), ())


def run(sensor, tracker, snapshots, rng):
    out = []
    for snap in snapshots:
        d = sensor.sense(snap, rng)
        out.append((snap, d, tracker.step(d)))
    return out


def test_tracks_follow_truth_better_than_detections():
    rng = np.random.default_rng(0)
    start = np.column_stack([np.linspace(20, 70, 10), np.linspace(-30, 30, 10)])
    vel = np.column_stack([np.full(10, -8.0), np.linspace(-5, 5, 10)])
    yaw = np.where(np.arange(10) % 2 == 0, 0.15, -0.1)
    snaps = [cars(k * DT, start, vel, yaw) for k in range(100)]
    sensor = RsuSensor(RsuSensorConfig(fov_deg=360.0))
    steps = run(sensor, Tracker(TrackerConfig()), snaps, rng)
    det_err, trk_err, vel_err = [], [], []
    for snap, d, tr in steps[20:]:
        real = d.truth_id >= 0
        rows = d.truth_id[real] - 100
        det_err.append(np.linalg.norm(d.position[real] - snap.position[rows], axis=1))
        ok = (tr.truth_id >= 0) & (tr.time_since_update_s == 0)  # coasting tracks (cars that
        rows = tr.truth_id[ok] - 100  # left the range) are judged by their sigma, not here
        trk_err.append(np.linalg.norm(tr.position[ok] - snap.position[rows], axis=1))
        vel_err.append(np.linalg.norm(tr.velocity[ok] - snap.velocity[rows], axis=1))
        assert len(tr) >= 8  # nearly every car is tracked at all times
    det_rmse = np.sqrt(np.mean(np.concatenate(det_err) ** 2))
    trk_rmse = np.sqrt(np.mean(np.concatenate(trk_err) ** 2))
    assert trk_rmse < 0.75 * det_rmse
    assert np.sqrt(np.mean(np.concatenate(vel_err) ** 2)) < 0.5  # [m/s]


def test_a_car_hidden_behind_a_building_keeps_its_id():
    # sensor south of a west-east road; a narrow building hides x ~ 34..46 of the road
    cfg = RsuSensorConfig(position_m=(40.0, -30.0), facing_deg=90.0, fov_deg=140.0)
    building = Occluder(np.array([[37, -20], [43, -20], [43, -18], [37, -18]], float), 20.0, "building")
    sensor = RsuSensor(cfg, [building])
    snaps = [cars(k * DT, [[0.0, 0.0]], [[10.0, 0.0]]) for k in range(80)]
    hidden = [not sensor.visible(s)[0] for s in snaps]
    assert sum(hidden) * DT >= 1.0  # the car really disappears for a second or more

    def ids_of_car(tracker_cfg, seed=5):
        steps = run(sensor, Tracker(tracker_cfg), snaps, np.random.default_rng(seed))
        return [set(tr.ids[tr.truth_id == 100].tolist()) for _, _, tr in steps]

    ids = ids_of_car(TrackerConfig(coast_time_s=2.0))
    first = next(i for i, h in enumerate(hidden) if h)
    last = max(i for i, h in enumerate(hidden) if h)
    before, after = ids[first - 1], ids[-1]
    assert len(before) == 1 and before == after
    # without enough coasting the same target comes back under a new id
    short = ids_of_car(TrackerConfig(coast_time_s=0.3))
    assert short[first - 1] and short[-1] and short[first - 1] != short[-1]
    assert last < len(snaps) - 10


def _single(t, x, y, truth_id=-1):
    return Detections(t, np.array([[x, y]]), np.zeros(1), np.zeros((1, 2)), np.array([4.5]),
                      np.array([1.9]), np.array([1.5]), np.zeros(1, np.int8), np.array([0.5]),
                      np.array([truth_id], dtype=np.int64))


def test_no_track_is_born_from_a_single_false_alarm():
    tracker = Tracker(TrackerConfig())
    assert len(tracker.step(_single(0.0, 10.0, 5.0))) == 0
    assert len(tracker.track_set(include_tentative=True)) == 1  # tentative, not reported
    for k in range(1, 5):
        assert len(tracker.step(Detections.empty(k * DT))) == 0
    assert len(tracker.track_set(include_tentative=True)) == 0  # and then deleted


def test_a_stream_of_false_alarms_never_confirms_a_track():
    sensor = RsuSensor(RsuSensorConfig(fov_deg=120.0, false_alarms_per_scan=3.0))
    empty = cars(0.0, np.zeros((0, 2)), np.zeros((0, 2)))
    tracker, rng = Tracker(TrackerConfig()), np.random.default_rng(11)
    for k in range(300):
        snap = Snapshot(k * DT, empty.ids, empty.classes, empty.position, empty.heading, empty.velocity,
                        empty.length, empty.width, empty.height, ())
        assert len(tracker.step(sensor.sense(snap, rng))) == 0


def test_confirmation_after_three_hits_and_deletion_after_coasting():
    tracker = Tracker(TrackerConfig(confirm_hits=3, coast_time_s=1.0))
    for k in range(3):
        out = tracker.step(_single(k * DT, 10.0, 0.0, truth_id=7))
    assert len(out) == 1 and out.status[0] == TrackStatus.CONFIRMED and out.truth_id[0] == 7
    sigma_fresh = out.position_sigma[0].copy()
    out = tracker.step(Detections.empty(0.8))
    assert len(out) == 1 and np.all(out.position_sigma[0] > sigma_fresh)  # coasting: less sure
    assert out.time_since_update_s[0] == pytest.approx(0.6)
    assert len(tracker.step(Detections.empty(1.3))) == 0  # > 1 s without a detection


def test_confidences_are_exposed_per_track():
    rng = np.random.default_rng(2)
    sensor = RsuSensor(RsuSensorConfig(fov_deg=360.0, false_alarms_per_scan=0.0))
    steps = run(sensor, Tracker(), [cars(k * DT, [[30.0, 0.0]], [[5.0, 2.0]]) for k in range(30)], rng)
    tr = steps[-1][2]
    assert tr.position_sigma.shape == (1, 2) and tr.size_sigma.shape == (1, 3)
    assert tr.position_cov.shape == (1, 2, 2) and tr.velocity_cov.shape == (1, 2, 2)
    assert 0 < tr.position_sigma.max() < TrackerConfig().measurement_position_sigma_m
    assert 0 < tr.speed_sigma[0] < 1.0 and 0 < tr.heading_sigma[0] < 0.05
    assert tr.speed[0] == pytest.approx(np.hypot(5, 2), abs=0.5)


def test_heading_flips_are_smoothed_away():
    rng = np.random.default_rng(4)
    sensor = RsuSensor(RsuSensorConfig(fov_deg=360.0, heading_flip_prob=0.3, false_alarms_per_scan=0.0))
    snaps = [cars(k * DT, [[20.0, -10.0]], [[6.0, 3.0]]) for k in range(40)]
    for snap, _, tr in run(sensor, Tracker(), snaps, rng)[5:]:
        assert abs(wrap_angle(tr.heading[0] - snap.heading[0])) < 0.1


def test_class_is_a_majority_vote():
    tracker = Tracker(TrackerConfig(confirm_hits=1))
    for k in range(5):
        d = _single(k * DT, 10.0, 0.0)
        cls = ObjectClass.PEDESTRIAN if k == 2 else ObjectClass.VEHICLE
        d = Detections(d.time_s, d.position, d.heading, d.velocity, d.length, d.width, d.height,
                       np.array([cls], np.int8), d.score, d.truth_id)
        out = tracker.step(d)
    assert out.classes[0] == ObjectClass.VEHICLE


def test_time_must_not_go_back():
    tracker = Tracker()
    tracker.step(Detections.empty(1.0))
    with pytest.raises(ValueError, match="before"):
        tracker.step(Detections.empty(0.5))


def test_position_only_measurements_also_track():
    rng = np.random.default_rng(6)
    sensor = RsuSensor(RsuSensorConfig(fov_deg=360.0, false_alarms_per_scan=0.0))
    cfg = TrackerConfig(use_detected_velocity=False)
    steps = run(sensor, Tracker(cfg), [cars(k * DT, [[30.0, 0.0]], [[8.0, 0.0]]) for k in range(40)], rng)
    tr = steps[-1][2]
    assert len(tr) == 1 and tr.velocity[0] == pytest.approx([8.0, 0.0], abs=0.6)


@pytest.mark.parametrize("dim_z, p", [(2, 0.999), (4, 0.999), (4, 0.95)])
def test_gate_is_the_chi_square_quantile(dim_z, p):
    from scipy.stats import chi2

    tracker = Tracker(TrackerConfig(use_detected_velocity=dim_z == 4, gate_probability=p))
    assert tracker.gate == float(chi2.ppf(p, dim_z))

