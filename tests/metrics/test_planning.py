"""Open-loop L2 (UniAD and VAD conventions) and collision on hand-computed plans."""

from __future__ import annotations

import numpy as np
import pytest

from coopdrive.geometry import waypoints_to_displacements
from coopdrive.metrics import planning as M

STRAIGHT = np.tile([5.0, 0.0], (6, 1))  # 10 m/s straight ahead, step-wise displacements


def _boxes(k, x, y, heading=0.0, length=4.0, width=2.0):
    k = np.atleast_1d(k)
    n = len(k)
    return {"k": k.astype(np.int8), "id": np.arange(n, dtype=np.int64), "cls": np.zeros(n, np.int8),
            "x": np.broadcast_to(x, n).astype(float), "y": np.broadcast_to(y, n).astype(float),
            "heading": np.full(n, heading, np.float32), "length": np.full(n, length, np.float32),
            "width": np.full(n, width, np.float32), "speed": np.zeros(n, np.float32)}


def test_plan_on_the_future_scores_zero():
    per = M.l2_per_sample(M.l2_errors(STRAIGHT[None], STRAIGHT[None]))
    assert np.all(per["uniad"] == 0.0) and np.all(per["vad"] == 0.0)


def test_known_offset_in_both_conventions():
    target = STRAIGHT[None]
    offset = np.cumsum(STRAIGHT, axis=0) + np.stack([np.zeros(6), 0.1 * np.arange(1, 7)], -1)  # 0.1 .. 0.6 m left
    plan = waypoints_to_displacements(offset)[None]
    per = M.l2_per_sample(M.l2_errors(plan, target))
    np.testing.assert_allclose(per["uniad"][0], [0.2, 0.4, 0.6], atol=1e-9)  # indices 1, 3, 5
    np.testing.assert_allclose(per["vad"][0], [0.15, 0.25, 0.35], atol=1e-9)  # running means
    s = M.summarise_l2(per)
    assert s["uniad"]["avg"] == pytest.approx(0.4) and s["vad"]["avg"] == pytest.approx(0.25)


def test_masked_steps_are_left_out_not_zero():
    errors = np.array([[0.1, 0.2, 0.3, 0.4, 0.5, 0.6], [1.0, 1.0, 1.0, 1.0, 9.0, 9.0]])
    valid = np.array([[True] * 6, [True] * 4 + [False] * 2])
    per = M.l2_per_sample(errors, valid)
    assert np.isnan(per["uniad"][1, 2])  # no ground truth at 3 s
    assert per["vad"][1, 2] == pytest.approx(1.0)  # mean of the 4 valid steps, the 9s excluded
    s = M.summarise_l2(per)
    assert s["uniad"]["3s"] == pytest.approx(0.6) and s["uniad"]["n_3s"] == 1  # the valid sample only
    assert s["uniad"]["1s"] == pytest.approx(0.6) and s["uniad"]["n_1s"] == 2
    assert s["vad"]["3s"] == pytest.approx((0.35 + 1.0) / 2)


def test_plan_through_a_box_collides_at_its_step_and_not_before():
    # the ego (5 x 2 m) passes x = 5, 10, 15, ...; a standing 4 m box centred at x = 15
    boxes = M.boxes_in_ego_frame(_boxes(np.arange(1, 7), 15.0, 0.0), np.zeros(3))
    hits = M.collision_steps(STRAIGHT, np.array([5.0, 2.0]), boxes)
    assert hits.tolist() == [False, False, True, False, False, False]  # ego at 10 (20) m spans 7.5..12.5 (17.5..22.5), the box 13..17
    per = M.collision_per_sample(hits[None], np.zeros((1, 6), bool))
    assert per["all"][0].tolist() == [False, True, True]  # at or before 1 s, 2 s, 3 s
    # beside the path, or there only at another time: no collision
    aside = M.boxes_in_ego_frame(_boxes(np.arange(1, 7), 15.0, 3.0), np.zeros(3))
    assert not M.collision_steps(STRAIGHT, np.array([5.0, 2.0]), aside).any()
    later = M.boxes_in_ego_frame(_boxes([6], 15.0, 0.0), np.zeros(3))
    assert not M.collision_steps(STRAIGHT, np.array([5.0, 2.0]), later).any()


def test_boxes_move_into_the_ego_frame():
    # the ego at (100, 50) heading north; a box 15 m north of it is 15 m ahead
    boxes = M.boxes_in_ego_frame(_boxes([3], 100.0, 65.0, heading=np.pi / 2), np.array([100.0, 50.0, np.pi / 2]))
    np.testing.assert_allclose(boxes["xy"][0], [15.0, 0.0], atol=1e-9)
    assert M.collision_steps(STRAIGHT, np.array([5.0, 2.0]), boxes)[2]


def test_skip_rule_leaves_out_steps_where_the_log_collides():
    plan_hits = np.array([[False, True, False, False, False, True]])
    gt_hits = np.array([[False, True, False, False, False, False]])
    per = M.collision_per_sample(plan_hits, gt_hits)
    assert per["all"][0].tolist() == [True, True, True]
    assert per["skip-gt"][0].tolist() == [False, False, True]
    s = M.summarise_collisions(per)
    assert s["skip-gt"]["skipped_steps"] == 1 and s["skip-gt"]["skipped_samples"] == 1
    assert s["all"]["1s"] == 1.0 and s["skip-gt"]["1s"] == 0.0


def test_invalid_steps_never_collide():
    per = M.collision_per_sample(np.ones((1, 6), bool), np.zeros((1, 6), bool), np.array([[True] + [False] * 5]))
    assert per["all"][0].tolist() == [True, True, True]
    per = M.collision_per_sample(np.array([[False, True] + [False] * 4]), np.zeros((1, 6), bool),
                                 np.array([[True] + [False] * 5]))
    assert not per["all"].any()


def test_headings_follow_the_plan_and_hold_when_standing():
    w = np.array([[1.0, 0.0], [1.0, 1.0], [1.0, 1.0], [0.0, 1.0], [0.0, 1.0], [0.0, 1.0]])
    h = M.plan_headings(w)
    np.testing.assert_allclose(h, [0.0, np.pi / 2, np.pi / 2, np.pi, np.pi, np.pi], atol=1e-12)
    assert np.all(M.plan_headings(np.zeros((6, 2))) == 0.0)
