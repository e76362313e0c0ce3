"""finalise_targets: the realised future as ego-frame displacements, validity at the end of
an episode, and the future boxes of everyone but the ego."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopdrive.data import schema as S
from coopdrive.data.rows import RowError
from coopdrive.data.targets import finalise_targets
from coopdrive.sim.truth import Snapshot


def _rows(poses, agent="ego_0", ego_id=1, steps=None, other_xy=(50.0, 0.0)):
    rows = []
    for i, pose in enumerate(poses):
        step = i if steps is None else steps[i]
        truth = Snapshot(
            time_s=0.5 * step, ids=np.array([ego_id, 7]), classes=np.array([0, 1], np.int8),
            position=np.array([pose[:2], [other_xy[0] + step, other_xy[1]]]), heading=np.array([pose[2], 0.0]),
            velocity=np.array([[1.0, 0.0], [2.0, 0.0]]), length=np.array([4.5, 0.5]),
            width=np.array([1.8, 0.5]), height=np.array([1.5, 1.7]), ego_rows=(0,))
        rows.append({"agent": agent, "step": step, "pose_true": np.asarray(pose, float), "ego_id": ego_id,
                     "truth": truth})
    return rows


def test_straight_drive_north_gives_forward_displacements():
    # heading north (pi/2) at 4 m per step: forward is +x in the ego frame
    poses = [(0.0, 4.0 * k, math.pi / 2) for k in range(10)]
    out = finalise_targets(_rows(poses))
    assert "truth" not in out[0]
    np.testing.assert_allclose(out[0]["target_disp"], np.tile([4.0, 0.0], (6, 1)), atol=1e-5)
    assert out[0]["target_valid"].all() and out[3]["target_valid"].all()
    assert out[4]["target_valid"].tolist() == [True] * 5 + [False]
    assert not out[9]["target_valid"].any() and not out[9]["target_disp"].any()


def test_turning_drive_displacements_sum_to_the_waypoint():
    # a left turn on a circle of radius 10 m, 0.2 rad per step
    poses = [(10 * math.sin(0.2 * k), 10 - 10 * math.cos(0.2 * k), 0.2 * k) for k in range(8)]
    out = finalise_targets(_rows(poses))
    way = np.cumsum(out[1]["target_disp"], axis=0)  # waypoints in the ego frame of step 1
    x1, y1, h1 = poses[1]
    x6, y6, _ = poses[1 + 6]
    c, s = math.cos(h1), math.sin(h1)
    expected = (c * (x6 - x1) + s * (y6 - y1), -s * (x6 - x1) + c * (y6 - y1))
    np.testing.assert_allclose(way[5], expected, atol=1e-5)
    assert way[5][1] > 0  # a left turn ends up on the left (+y)


def test_future_boxes_exclude_the_ego_and_stop_at_the_end():
    out = finalise_targets(_rows([(float(k), 0.0, 0.0) for k in range(8)]))
    boxes = out[0]["future_boxes"]
    assert set(boxes) == {name for name, _ in S.BOX_FIELDS}
    assert boxes["k"].tolist() == [1, 2, 3, 4, 5, 6] and (boxes["id"] == 7).all()
    np.testing.assert_allclose(boxes["x"], 50.0 + np.arange(1, 7))  # truth at step k, not step 0
    assert out[5]["future_boxes"]["k"].tolist() == [1, 2]  # steps 6 and 7 exist, then the episode ends


def test_a_gap_in_the_steps_ends_the_future():
    out = finalise_targets(_rows([(float(k), 0.0, 0.0) for k in range(5)], steps=[0, 1, 2, 4, 5]))
    assert out[0]["target_valid"].tolist() == [True, True, False, False, False, False]


def test_agents_are_finalised_separately_and_order_is_kept():
    a = _rows([(float(k), 0.0, 0.0) for k in range(8)], agent="ego_0", ego_id=1)
    b = _rows([(0.0, -2.0 * k, -math.pi / 2) for k in range(8)], agent="ego_1", ego_id=2)
    rows = [r for pair in zip(a, b) for r in pair]
    out = finalise_targets(rows)
    assert [r["agent"] for r in out] == [r["agent"] for r in rows]
    np.testing.assert_allclose(out[1]["target_disp"][0], [2.0, 0.0], atol=1e-6)  # heading south, moving south
    assert 7 in out[1]["future_boxes"]["id"] and 2 not in out[1]["future_boxes"]["id"]  # ego_1 is id 2


def test_errors_name_the_problem():
    rows = _rows([(0.0, 0.0, 0.0)] * 2)
    del rows[1]["truth"]
    with pytest.raises(RowError, match="missing 'truth'"):
        finalise_targets(rows)
    rows = _rows([(0.0, 0.0, 0.0)] * 2, steps=[3, 3])
    with pytest.raises(RowError, match="two rows for step 3"):
        finalise_targets(rows)
