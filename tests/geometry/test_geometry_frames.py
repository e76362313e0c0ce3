"""coopdrive.geometry.frames: angles and frames: wrapping, rotations, world <-> ego frame, plan displacements."""

import numpy as np
import pytest

from coopdrive import geometry as g


def test_wrap_angle_range():
    a = np.array([-7.0, -np.pi, 0.0, np.pi, 3 * np.pi + 0.1])
    w = g.wrap_angle(a)
    assert np.all(w >= -np.pi) and np.all(w < np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)

def test_world_to_ego_frame_is_x_forward_y_left():
    ego, heading = np.array([10.0, 5.0]), np.pi / 2  # facing north
    pts = np.array([[10.0, 8.0], [7.0, 5.0]])  # 3 m ahead, 3 m to the left (west)
    np.testing.assert_allclose(g.world_to_frame(pts, ego, heading), [[3.0, 0.0], [0.0, 3.0]], atol=1e-12)
    np.testing.assert_allclose(g.frame_to_world(g.world_to_frame(pts, ego, heading), ego, heading), pts)
    assert g.heading_to_frame(np.array([np.pi]), heading)[0] == pytest.approx(np.pi / 2)

def test_rotation_matrices_match_rotate():
    angles = np.array([0.3, -1.2])
    v = np.array([1.0, 2.0])
    np.testing.assert_allclose(g.rotation(angles) @ v, np.stack([g.rotate(v, a) for a in angles]))

def test_ego_frame_round_trip_and_plan_displacements():
    pose, heading = np.array([10.0, -4.0]), 0.7
    pts = np.random.default_rng(0).normal(size=(5, 2)) * 10
    np.testing.assert_allclose(g.frame_to_world(g.world_to_frame(pts, pose, heading), pose, heading), pts, atol=1e-12)
    ahead = g.frame_to_world(np.array([1.0, 0.0]), pose, heading) - pose
    np.testing.assert_allclose(ahead, [np.cos(heading), np.sin(heading)], atol=1e-12)
    # the ego frame is the rotation by -heading: the same numbers as rotate(..., -heading)
    np.testing.assert_array_equal(g.world_to_frame(pts, pose, heading), g.rotate(pts - pose, -heading))
    disp = np.array([[1.0, 0.0], [1.0, 0.5], [0.5, 0.5]])
    np.testing.assert_allclose(g.displacements_to_waypoints(disp), [[1.0, 0.0], [2.0, 0.5], [2.5, 1.0]])
    np.testing.assert_allclose(g.waypoints_to_displacements(g.displacements_to_waypoints(disp)), disp)

def test_wrap_angle_gives_a_float_for_a_scalar():
    assert isinstance(g.wrap_angle(3 * np.pi), float) and g.wrap_angle(3 * np.pi) == pytest.approx(-np.pi)
    assert g.wrap_angle(np.array([0.5])).shape == (1,)
