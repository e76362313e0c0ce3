"""The batched Kalman filter bank against filterpy's KalmanFilter per track, scan by scan.

Each stream is recorded once and fed to two trackers that differ only in
``TrackerConfig.kalman_backend``; every field of every track set (confirmed, and with
the tentative tracks) must agree to 1e-9 absolute, integers exactly.
"""

from dataclasses import fields, replace

import numpy as np
import pytest

from coopdrive.config import ConfigError, from_dict
from coopdrive.scenario import load_scenario
from coopdrive.sensors.config import TrackerConfig
from coopdrive.sensors.rsu import Detections, RsuSensor
from coopdrive.sim.truth import ObjectClass
from coopdrive.sim.world import World
from coopdrive.tracking import BatchedCvFilter, Tracker, TrackSet

ATOL = 1e-9  # [m, m/s, rad, ...] batched vs per-track filterpy; float64 reordering is ~1e-14
SIZES = {ObjectClass.VEHICLE: (4.6, 1.9, 1.5), ObjectClass.PEDESTRIAN: (0.6, 0.6, 1.7),
         ObjectClass.CYCLIST: (1.8, 0.6, 1.7)}  # length, width, height [m]


def synthetic_stream(seed: int, n_pairs: int = 6, n_scans: int = 70) -> list[Detections]:
    """Pairs of targets that cross at one point at the same moment (one east-bound, one
    north-bound), each born and dying at its own scan, detected with probability 0.85,
    plus Poisson false alarms, heading flips, class errors and irregular scan intervals
    (some of them 0 s); detections in shuffled order."""
    rng = np.random.default_rng(seed)
    dts = rng.choice([0.1, 0.1, 0.1, 0.05, 0.2, 0.0], size=n_scans)
    times = np.cumsum(dts) - dts[0]
    n = 2 * n_pairs
    cross_at = np.column_stack([rng.uniform(-40, 40, n_pairs), rng.uniform(-40, 40, n_pairs)]).repeat(2, axis=0)
    cross_t = rng.uniform(1.5, 4.5, n_pairs).repeat(2)
    speed = rng.uniform(1.0, 12.0, n)
    direction = np.where(np.arange(n) % 2 == 0, 0.0, np.pi / 2) + rng.normal(0, 0.05, n)
    vel = speed[:, None] * np.column_stack([np.cos(direction), np.sin(direction)])
    born = rng.uniform(0.0, 2.0, n)
    dies = born + rng.uniform(3.0, 6.0, n)
    cls = rng.choice([ObjectClass.VEHICLE, ObjectClass.PEDESTRIAN, ObjectClass.CYCLIST], size=n)
    size = np.array([SIZES[c] for c in cls])
    stream = []
    for t in times:
        seen = np.flatnonzero((born <= t) & (t < dies) & (rng.random(n) < 0.85))
        k = len(seen)
        pos = cross_at[seen] + vel[seen] * (t - cross_t[seen])[:, None] + rng.normal(0, 0.15, (k, 2))
        v = vel[seen] + rng.normal(0, 0.3, (k, 2))
        heading = direction[seen] + rng.normal(0, 0.03, k) + np.pi * (rng.random(k) < 0.1)
        classes = np.where(rng.random(k) < 0.1, ObjectClass.UNKNOWN, cls[seen]).astype(np.int8)
        box = size[seen] * (1 + rng.normal(0, 0.03, (k, 3)))
        n_false = rng.poisson(1.0)
        pos = np.concatenate([pos, rng.uniform(-60, 60, (n_false, 2))])
        v = np.concatenate([v, rng.normal(0, 2.0, (n_false, 2))])
        heading = np.concatenate([heading, rng.uniform(-np.pi, np.pi, n_false)])
        classes = np.concatenate([classes, np.zeros(n_false, np.int8)])
        box = np.concatenate([box, np.tile(SIZES[ObjectClass.VEHICLE], (n_false, 1))])
        truth = np.concatenate([100 + seen, np.full(n_false, -1)]).astype(np.int64)
        order = rng.permutation(len(truth))
        stream.append(Detections(float(t), pos[order], heading[order], v[order], box[order, 0],
                                 box[order, 1], box[order, 2], classes[order],
                                 np.full(len(truth), 0.8), truth[order]))
    return stream


@pytest.fixture(scope="module")
def world_stream() -> list[Detections]:
    """40 scans (4 s at 10 Hz) of a seeded dense intersection seen by its first RSU."""
    cfg = load_scenario("intersection-dense")
    world = World(cfg)
    world.reset(seed=3)
    frames = []
    for _ in range(8):
        world.step(None, on_frame=frames.append)
    sensor, rng = RsuSensor(cfg.rsus[0], world.occluders), np.random.default_rng(3)
    return [sensor.sense(frame, rng) for frame in frames]


def assert_same_tracks(a: TrackSet, b: TrackSet) -> None:
    assert a.time_s == b.time_s
    for f in fields(TrackSet):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "time_s":
            continue
        assert x.dtype == y.dtype, f.name
        if np.issubdtype(x.dtype, np.floating):
            np.testing.assert_allclose(x, y, rtol=0, atol=ATOL, err_msg=f.name)
        else:
            np.testing.assert_array_equal(x, y, err_msg=f.name)


def compare_backends(stream: list[Detections], config: TrackerConfig) -> dict:
    """Feed ``stream`` to a batched and a filterpy tracker; assert equal track sets at every
    scan; return counts that show what the stream exercised."""
    batched = Tracker(replace(config, kalman_backend="batched"))
    reference = Tracker(replace(config, kalman_backend="filterpy"))
    seen = {"deleted": 0, "confirmed_max": 0, "coasting": 0, "tentative": 0}
    for d in stream:
        a, b = batched.step(d), reference.step(d)
        assert_same_tracks(a, b)
        assert_same_tracks(batched.track_set(include_tentative=True), reference.track_set(include_tentative=True))
        assert batched.last_deleted == reference.last_deleted
        seen["deleted"] += len(batched.last_deleted)
        seen["confirmed_max"] = max(seen["confirmed_max"], len(a))
        seen["coasting"] += int(np.count_nonzero(a.time_since_update_s > 0))
        seen["tentative"] += len(batched.track_set(include_tentative=True)) - len(a)
    seen["births"] = batched.next_id - batched.first_id
    assert isinstance(batched.filters, BatchedCvFilter)
    assert type(reference.filters.filters[0]).__module__.startswith("filterpy")
    return seen


@pytest.mark.parametrize("config", [
    TrackerConfig(),
    TrackerConfig(use_detected_velocity=False),
    TrackerConfig(confirm_hits=1, size_window=3, coast_time_s=0.5),  # ring buffer wraps; no tentative stage
], ids=["default", "position-only", "confirm-at-once"])
@pytest.mark.parametrize("seed", [0, 1])
def test_batched_equals_filterpy_on_crossing_targets(config, seed):
    seen = compare_backends(synthetic_stream(seed), config)
    assert seen["births"] > 12 and seen["deleted"] > 5  # births and deaths, false alarms among them
    assert seen["confirmed_max"] >= 6 and seen["coasting"] > 0  # misses: tracks coasted
    if config.confirm_hits > 1:
        assert seen["tentative"] > 0


@pytest.mark.parametrize("use_velocity", [True, False])
def test_batched_equals_filterpy_on_a_world_stream(world_stream, use_velocity):
    seen = compare_backends(world_stream, TrackerConfig(use_detected_velocity=use_velocity))
    assert seen["confirmed_max"] >= 10 and seen["births"] > seen["confirmed_max"]


def test_reset_forgets_everything():
    stream = synthetic_stream(2, n_scans=30)
    tracker = Tracker()
    first = [tracker.step(d) for d in stream]
    tracker.reset()
    for d, before in zip(stream, first):
        after = tracker.step(d)
        for f in fields(TrackSet):
            np.testing.assert_array_equal(getattr(after, f.name), getattr(before, f.name), err_msg=f.name)


def test_a_track_set_is_a_copy_of_the_tracker_state():
    tracker = Tracker(TrackerConfig(confirm_hits=1))
    for d in synthetic_stream(3, n_scans=10):
        out = tracker.step(d)
    assert len(out) > 0
    before = tracker.track_set()
    for f in fields(TrackSet):
        value = getattr(out, f.name)
        if isinstance(value, np.ndarray):
            value[...] = 0
    for f in fields(TrackSet):
        np.testing.assert_array_equal(getattr(tracker.track_set(), f.name), getattr(before, f.name), err_msg=f.name)


@pytest.mark.parametrize("value", ["ukf", "Batched", ""])
def test_unknown_kalman_backend_is_refused(value):
    with pytest.raises(ConfigError, match=r"kalman_backend='.*' is not allowed; expected one of \['batched', 'filterpy'\]"):
        TrackerConfig(kalman_backend=value)


def test_the_retired_numpy_backend_points_to_batched():
    with pytest.raises(ConfigError, match="kalman_backend='numpy'.*replaced by 'batched'"):
        from_dict(TrackerConfig, {"kalman_backend": "numpy"})
    assert TrackerConfig().kalman_backend == "batched"


def test_association_is_the_full_gated_assignment(world_stream):
    """The gated pairs are taken as they are when no track or detection has two, and
    linear_sum_assignment decides otherwise: either way, the pairs of the full Hungarian
    assignment on the gated cost matrix, in its order (rows ascending)."""
    from scipy.optimize import linear_sum_assignment

    from coopdrive.tracking import NO_MATCH_COST

    tracker, ways = Tracker(TrackerConfig()), {"shortcut": 0, "solved": 0}
    associate = tracker._associate

    def checked(z):  # called by update on the predicted state
        got_rows, got_cols, got_s_inv = associate(z)
        if len(tracker.tracks) and len(z):
            x, p, m = tracker.filters.x, tracker.filters.P, tracker.dim_z
            s_inv = np.linalg.inv(p[:, :m, :m] + tracker.R)
            innov = z[None, :, :] - x[:, None, :m]
            d2 = np.einsum("tdm,tmn,tdn->td", innov, s_inv, innov)
            cost = np.where(d2 <= tracker.gate, d2, NO_MATCH_COST)
            rows, cols = linear_sum_assignment(cost)
            ok = cost[rows, cols] < NO_MATCH_COST
            np.testing.assert_array_equal(got_rows, rows[ok])
            np.testing.assert_array_equal(got_cols, cols[ok])
            assert got_s_inv.tobytes() == s_inv[rows[ok]].tobytes()
            r, c = np.nonzero(d2 <= tracker.gate)
            unique = len(set(r.tolist())) == len(r) and len(set(c.tolist())) == len(c)
            ways["shortcut" if unique else "solved"] += 1
        return got_rows, got_cols, got_s_inv

    tracker._associate = checked
    for stream in (synthetic_stream(0), synthetic_stream(1, n_pairs=12), world_stream):
        tracker.reset()
        for d in stream:
            tracker.update(d)
    assert ways["shortcut"] > 20 and ways["solved"] > 5, ways  # both ways were taken


def test_track_set_within_a_radius_is_the_selection_of_the_whole_set():
    tracker, checked = Tracker(TrackerConfig()), 0
    centre, radius = np.array([5.0, -10.0]), 35.0
    for d in synthetic_stream(3):
        tracker.update(d)
        whole, near = tracker.track_set(), tracker.track_set(within=(centre, radius))
        rows = np.flatnonzero(np.hypot(*(whole.position - centre).T) <= radius)
        for f in fields(TrackSet):
            a, b = getattr(whole, f.name), getattr(near, f.name)
            expected = a if f.name == "time_s" else a[rows]
            assert np.asarray(expected).tobytes() == np.asarray(b).tobytes(), f.name  # bit for bit
        checked += 0 < len(near) < len(whole)
    assert checked > 5  # the radius cut some tracks off, and kept some
