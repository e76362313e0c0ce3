"""Geometry helpers: frames, boxes, overlap, IoU, segments, polygons."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopdrive import geometry as g
from coopdrive.sim.truth import Snapshot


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


def test_box_corners_match_snapshot_corners():
    rng = np.random.default_rng(0)
    n = 5
    snap = Snapshot(0.0, np.arange(n), np.zeros(n, np.int8), rng.normal(size=(n, 2)), rng.normal(size=n),
                    np.zeros((n, 2)), rng.uniform(1, 5, n), rng.uniform(1, 2, n), np.ones(n), ())
    np.testing.assert_array_equal(g.box_corners(snap.position, snap.heading, snap.length, snap.width), snap.corners())
    assert np.all(g.polygon_area(snap.corners()) > 0)  # counter-clockwise


def _box(x, y, h=0.0, length=4.0, width=2.0):
    return g.box_corners(np.array([[x, y]]), np.array([h]), np.array([length]), np.array([width]))


def test_sat_overlap_cases():
    a = _box(0, 0)
    others = np.concatenate([_box(3.9, 0), _box(4.1, 0), _box(0, 1.9), _box(2.5, 2.5, np.pi / 4), _box(3.5, 3.5, np.pi / 4)])
    np.testing.assert_array_equal(g.boxes_overlap(a, others)[0], [True, False, True, True, False])


def test_iou_known_values():
    a = _box(0, 0)
    np.testing.assert_allclose(g.box_iou(a, a), [[1.0]])
    np.testing.assert_allclose(g.box_iou(a, _box(2, 0)), [[1 / 3]])  # half overlap: 4 / (8 + 8 - 4)
    np.testing.assert_allclose(g.box_iou(a, _box(10, 0)), [[0.0]])
    sq = _box(0, 0, 0.0, 2.0, 2.0)
    diamond = _box(0, 0, np.pi / 4, 2.0, 2.0)  # a square and itself turned 45 deg: octagon
    octagon = 8 * (np.sqrt(2) - 1)  # area of the regular octagon inscribed
    np.testing.assert_allclose(g.box_intersection_area(sq, diamond), [[octagon]], rtol=1e-9)
    # 3D: same footprint, heights 1 and 2 -> IoU 1/2
    np.testing.assert_allclose(g.box_iou(a, a, np.array([1.0]), np.array([2.0])), [[0.5]])


@settings(max_examples=60, deadline=None)
@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-np.pi, np.pi), st.floats(0.5, 5), st.floats(0.5, 3))
def test_iou_symmetric_bounded_and_consistent_with_sat(x, y, h, length, width):
    a, b = _box(0, 0, 0.3), _box(x, y, h, length, width)
    iou_ab, iou_ba = g.box_iou(a, b)[0, 0], g.box_iou(b, a)[0, 0]
    assert 0.0 <= iou_ab <= 1.0 + 1e-9
    assert iou_ab == pytest.approx(iou_ba, abs=1e-9)
    if iou_ab > 1e-6:
        assert g.boxes_overlap(a, b)[0, 0]


def test_segment_hits_fraction_and_misses():
    t = g.segment_hits(np.array([[0.0, 0.0], [0.0, 0.0]]), np.array([[10.0, 0.0], [0.0, 10.0]]),
                       np.array([[4.0, -1.0]]), np.array([[4.0, 1.0]]))
    assert t[0, 0] == pytest.approx(0.4)
    assert np.isinf(t[1, 0])
    assert g.segments_intersect(np.array([[0.0, 0.0]]), np.array([[10.0, 0.0]]),
                                np.array([[4.0, -1.0]]), np.array([[4.0, 1.0]]))[0, 0]


def test_ray_hits_in_direction_units():
    s = g.ray_hits(np.array([0.0, 0.0]), np.array([[2.0, 0.0], [-1.0, 0.0]]),
                   np.array([[4.0, -1.0]]), np.array([[4.0, 1.0]]))
    assert s[0, 0] == pytest.approx(2.0)  # 2 direction-lengths = 4 m
    assert np.isinf(s[1, 0])


def test_points_in_l_shaped_polygon():
    poly = np.array([[0, 0], [4, 0], [4, 1], [1, 1], [1, 4], [0, 4]], dtype=float)
    pts = np.array([[0.5, 0.5], [3.5, 0.5], [0.5, 3.5], [2.0, 2.0], [5.0, 0.5]])
    np.testing.assert_array_equal(g.points_in_polygon(pts, poly), [True, True, True, False, False])


def test_polygon_edges_owner():
    s, e, owner = g.polygon_edges([_box(0, 0)[0], _box(5, 0)[0]])
    assert s.shape == (8, 2) and e.shape == (8, 2)
    np.testing.assert_array_equal(owner, [0, 0, 0, 0, 1, 1, 1, 1])
    np.testing.assert_allclose(e[3], s[0])  # closed


def _turn(radius: float, lead_m: float = 30.0) -> np.ndarray:
    """A straight lead-in along +x, a quarter circle to the left, a straight lead-out."""
    lead = np.stack([np.arange(-lead_m, 0.0, 1.0), np.zeros(int(lead_m))], axis=-1)
    t = np.linspace(0.0, np.pi / 2, 40)
    arc = np.stack([radius * np.sin(t), radius * (1 - np.cos(t))], axis=-1)
    out = arc[-1] + np.stack([np.zeros(20), np.arange(1.0, 21.0)], axis=-1)
    return np.vstack([lead, arc, out])


def test_curve_speeds_take_the_bend_at_the_lateral_limit_and_brake_for_it_in_time():
    pts = _turn(9.0)
    v = g.curve_speeds(pts, lat_accel=3.0, decel=2.0)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    on_arc = (s > 30.0 + 3.0) & (s < 30.0 + 9.0 * np.pi / 2 - 3.0)
    np.testing.assert_allclose(v[on_arc], np.sqrt(3.0 * 9.0), rtol=0.02)  # v^2 / R = a_lat
    # before the bend: the braking envelope from the bend speed, v^2 = v_b^2 + 2 d (distance),
    # from where the curvature (read over CURVATURE_BASE_M) reaches its full value
    far = s < 20.0
    start = 30.0 + np.array([0.0, g.CURVATURE_BASE_M])
    low, high = (np.sqrt(27.0 + 2.0 * 2.0 * (b - s[far])) for b in start)
    assert np.all(v[far] >= low - 1e-9) and np.all(v[far] <= high + 1e-9)
    assert np.all(np.diff(v[s < 30.0]) <= 1e-9)  # slowing down toward it
    assert np.isinf(v[-1])  # past the bend nothing limits the speed
    # a straight line never limits; repeated points (a clipped route end) change nothing
    line = np.stack([np.arange(20.0), np.zeros(20)], axis=-1)
    assert np.all(np.isinf(g.curve_speeds(np.vstack([line, line[-1:], line[-1:]]), 3.0, 2.0)))
    # a tighter bend is taken slower
    assert g.curve_speeds(_turn(5.0), 3.0, 2.0).min() < g.curve_speeds(_turn(20.0), 3.0, 2.0).min()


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


def test_paired_and_all_pairs_overlap_agree():
    rng = np.random.default_rng(3)
    n = 40
    a = g.box_corners(rng.uniform(-5, 5, (n, 2)), rng.uniform(-3, 3, n), rng.uniform(1, 5, n), rng.uniform(0.5, 2, n))
    b = g.box_corners(rng.uniform(-5, 5, (n, 2)), rng.uniform(-3, 3, n), rng.uniform(1, 5, n), rng.uniform(0.5, 2, n))
    paired = g.paired_boxes_overlap(a, b)
    np.testing.assert_array_equal(paired, np.diag(g.boxes_overlap(a, b)))
    np.testing.assert_array_equal(paired, g.convex_overlap(a, b))  # the general polygon test agrees on boxes
    assert 0 < paired.sum() < n  # both outcomes occur


def test_points_in_convex_on_the_edge_and_with_tolerance():
    square = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])  # counter-clockwise
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0 + 1e-12, 0.0], [2.0, 0.0]])
    np.testing.assert_array_equal(g.points_in_convex(pts, square), [True, True, False, False])
    np.testing.assert_array_equal(g.points_in_convex(pts, square, tolerance=1e-9), [True, True, True, False])


def test_projection_onto_a_polyline_one_point_or_many():
    line = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    arc = g.polyline_arclength(line)
    np.testing.assert_array_equal(arc, [0.0, 10.0, 20.0])
    s, lat = g.project_on_polyline(np.array([[4.0, 1.5], [12.0, 5.0], [-3.0, -2.0]]), line, arc)
    np.testing.assert_allclose(s, [4.0, 15.0, 0.0])
    np.testing.assert_allclose(lat, [1.5, -2.0, -np.hypot(3.0, 2.0)])  # left positive
    one_s, one_lat = g.project_on_polyline(np.array([4.0, 1.5]), line, arc)
    assert one_s.shape == () and float(one_s) == s[0] and float(one_lat) == lat[0]


def test_route_poses_clamp_and_the_planner_path_extends():
    line = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    xy, h = g.interp_polyline(line, g.polyline_arclength(line), np.array([-5.0, 15.0, 30.0]))
    np.testing.assert_allclose(xy, [[0.0, 0.0], [10.0, 5.0], [10.0, 10.0]])
    np.testing.assert_allclose(h, [0.0, np.pi / 2, np.pi / 2])
    path = g.Polyline(np.vstack([line, line[-1:]]))  # a repeated end point is dropped
    assert len(path.points) == 3
    xy, h = path.pose_at(np.array([-5.0, 15.0, 30.0]))
    np.testing.assert_allclose(xy, [[-5.0, 0.0], [10.0, 5.0], [10.0, 20.0]], atol=1e-12)  # straight on past both ends
    s, lat = path.project(np.array([[4.0, 1.5]]))
    np.testing.assert_allclose([s[0], lat[0]], [4.0, 1.5])
    stub = g.Polyline(np.array([[2.0, 3.0]]))  # nothing left of the route: straight ahead
    np.testing.assert_allclose(stub.pose_at(np.array([1.0]))[0], [[3.0, 3.0]])
