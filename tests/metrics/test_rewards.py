"""The reward terms on hand-built scenes: at-fault, time to collision and the comfort terms,
each against a value worked out by hand."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from coopdrive.config import ConfigError
from coopdrive.metrics.rewards import (TERMS, TTC_DT_S, TTC_HORIZON_S, RewardConfig, at_fault, comfort_terms,
                                       nearest_other, time_to_collision)
from coopdrive.sim.truth import ObjectClass, Snapshot

LENGTH, WIDTH = 4.0, 2.0  # [m] every box below


def scene(*users: tuple[float, float, float, float, float]) -> Snapshot:
    """users: (x, y, heading, vx, vy) each; row 0 is the ego."""
    u = np.array(users, dtype=np.float64).reshape(-1, 5)
    n = len(u)
    return Snapshot(time_s=0.0, ids=np.arange(n, dtype=np.int64), classes=np.full(n, ObjectClass.VEHICLE, np.int8),
                    position=u[:, :2], heading=u[:, 2], velocity=u[:, 3:], length=np.full(n, LENGTH),
                    width=np.full(n, WIDTH), height=np.full(n, 1.5), ego_rows=(0,))


EGO = (0.0, 0.0, 0.0, 10.0, 0.0)  # at the origin, heading east at 10 m/s


def brute_force_ttc(snap: Snapshot, row: int) -> float:
    """Every road user against the ego at every instant of the horizon: the reference."""
    from coopdrive.geometry import box_corners, paired_boxes_overlap

    for t in np.arange(0.0, TTC_HORIZON_S + 1e-9, TTC_DT_S):
        xy = snap.position + t * snap.velocity
        boxes = box_corners(xy, snap.heading, snap.length, snap.width)
        hit = paired_boxes_overlap(np.broadcast_to(boxes[row], boxes.shape), boxes)
        hit[row] = False
        if hit.any():
            return float(t)
    return math.inf


# ---------------------------------------------------------------- at fault
def test_a_moving_ego_that_drives_into_the_car_ahead_is_at_fault():
    assert at_fault(scene(EGO, (4.5, 0.0, 0.0, 5.0, 0.0)), 0, "vehicle")  # bearing 0 deg, the other moving


def test_an_ego_hit_from_behind_is_not_at_fault():
    assert not at_fault(scene(EGO, (-4.5, 0.0, 0.0, 15.0, 0.0)), 0, "vehicle")  # bearing 180 > 150 deg


def test_a_stopped_ego_is_never_at_fault_not_even_against_an_occluder():
    stopped = (0.0, 0.0, 0.0, 0.0, 0.0)
    assert not at_fault(scene(stopped, (4.5, 0.0, 0.0, 5.0, 0.0)), 0, "vehicle")
    assert not at_fault(scene(stopped), 0, "occluder")
    assert at_fault(scene((0.0, 0.0, 0.0, 0.5, 0.0)), 0, "occluder")  # creeping at 0.5 m/s is moving


def test_a_moving_ego_is_at_fault_against_an_occluder_even_alone():
    assert at_fault(scene(EGO), 0, "occluder")
    assert not at_fault(scene(EGO), 0, "vehicle")  # no other road user to have hit


def test_a_side_hit_blames_the_ego_only_when_the_other_stands():
    # the other at bearing 120 deg (behind the ego's side, not from behind): 90 < 120 < 150
    x, y = 3.0 * math.cos(math.radians(120)), 3.0 * math.sin(math.radians(120))
    assert not at_fault(scene(EGO, (x, y, 0.0, 8.0, 0.0)), 0, "vehicle")  # it drove into the ego
    assert at_fault(scene(EGO, (x, y, 0.0, 0.0, 0.0)), 0, "vehicle")  # a standing road user: the ego's fault


def test_the_nearest_road_user_is_the_one_judged():
    snap = scene(EGO, (-4.5, 0.5, 0.0, 15.0, 0.0), (20.0, 0.0, 0.0, 0.0, 0.0))
    assert nearest_other(snap, 0) == 1 and nearest_other(scene(EGO), 0) == -1
    assert not at_fault(snap, 0, "vehicle")  # the nearest came from behind; the far one ahead does not count


# ---------------------------------------------------------------- time to collision
def test_ttc_to_a_standing_car_ahead_is_the_first_sample_with_overlapping_boxes():
    # gap from the ego's front (x = 2) to the other's rear (x = 28 - 2 = 26) is 24 m at 10 m/s:
    # contact at 2.4 s, so the first 0.25 s sample with overlapping boxes is 2.5 s
    assert time_to_collision(scene(EGO, (28.0, 0.0, 0.0, 0.0, 0.0)), 0) == pytest.approx(2.5)


def test_ttc_uses_both_velocities():
    # the other drives away at 5 m/s: 24 m closed at 5 m/s -> 4.8 s -> sample 5.0 s (the horizon, inclusive)
    assert time_to_collision(scene(EGO, (28.0, 0.0, 0.0, 5.0, 0.0)), 0) == pytest.approx(TTC_HORIZON_S)
    assert time_to_collision(scene(EGO, (28.0, 0.0, 0.0, 6.0, 0.0)), 0) == math.inf  # 6 s: beyond the horizon
    assert time_to_collision(scene(EGO, (28.0, 0.0, math.pi, -10.0, 0.0)), 0) == pytest.approx(1.25)  # head on: 1.2 s


def test_ttc_is_zero_when_overlapping_and_inf_when_paths_do_not_cross():
    assert time_to_collision(scene(EGO, (3.0, 0.0, 0.0, 0.0, 0.0)), 0) == 0.0
    assert time_to_collision(scene(EGO, (28.0, 2.5, 0.0, 0.0, 0.0)), 0) == math.inf  # 2.5 m lateral > 2 m of widths
    assert time_to_collision(scene(EGO), 0) == math.inf
    assert TTC_DT_S == 0.25  # the sample spacing the hand values above assume


# ---------------------------------------------------------------- comfort
def test_comfort_terms_by_hand():
    speeds = np.array([10.0, 11.0, 13.0, 16.0, 20.0, 25.0])  # the previous step's last frame, then 5 frames
    yaw = np.array([0.1, 0.1, -0.1, 0.0, 0.0])  # [rad/s] per frame
    jerk, lateral = comfort_terms(speeds, yaw, 0.1)
    # accelerations 10, 20, 30, 40, 50 m/s^2: jerk 100 m/s^3 throughout
    assert jerk == pytest.approx(100.0)
    # |v a_lat| per frame: 11 * 0.1, 13 * 0.1, 16 * 0.1, 0, 0 -> mean 4.0 / 5
    assert lateral == pytest.approx(0.8)


def test_steady_straight_driving_costs_no_comfort():
    assert comfort_terms(np.full(6, 12.0), np.zeros(5), 0.1) == (0.0, 0.0)


def test_one_frame_has_no_jerk_but_a_lateral_acceleration():
    jerk, lateral = comfort_terms(np.array([10.0, 12.0]), np.array([0.5]), 0.1)
    assert jerk == 0.0 and lateral == pytest.approx(6.0)  # 12 m/s * 0.5 rad/s


# ---------------------------------------------------------------- weights
def test_the_reward_is_the_weighted_sum_of_the_terms():
    cfg = RewardConfig()
    terms = dict.fromkeys(TERMS, 0.0) | {"progress": 5.0, "collision": 1.0, "jerk": 2.0}
    assert cfg.weighted(terms) == pytest.approx(0.1 * 5.0 - 5.0 - 0.01 * 2.0)


@pytest.mark.parametrize("field, value", [("collision", 1.0), ("progress", -0.1), ("ttc_threshold_s", 6.0),
                                          ("price_per_byte", -1e-4)])
def test_reward_weights_of_the_wrong_sign_are_refused(field, value):
    with pytest.raises(ConfigError, match=f"{field}="):
        RewardConfig(**{field: value})


def test_time_to_collision_equals_testing_every_pair_at_every_instant_on_random_scenes():
    rng = np.random.default_rng(7)
    found = 0
    for _ in range(200):
        n = int(rng.integers(1, 12))
        users = np.column_stack([rng.uniform(-40, 40, (n, 2)), rng.uniform(-np.pi, np.pi, n),
                                 rng.uniform(-12, 12, (n, 2))])
        snap = dataclasses.replace(scene(*map(tuple, users)), length=rng.uniform(0.5, 12.0, n),
                                   width=rng.uniform(0.5, 2.6, n))
        want = brute_force_ttc(snap, 0)
        assert time_to_collision(snap, 0) == want
        found += math.isfinite(want)
    assert 20 < found < 180  # the scenes hold both collisions and misses
