"""coopdrive.geometry.boxes: oriented boxes and convex polygons: corners, overlap, inside tests, IoU."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopdrive import geometry as g
from coopdrive.sim.truth import Snapshot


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


def test_paired_overlap_agrees_with_the_general_polygon_test_touching_included():
    rng = np.random.default_rng(11)
    # random boxes (no ties) and integer axis-aligned ones that often just touch: the
    # separating-axis test on unit axes and convex_overlap's unnormalised normals agree
    n = 400
    a = g.box_corners(rng.normal(size=(n, 2)) * 4, rng.uniform(-4, 4, n), rng.uniform(0.5, 12, n), rng.uniform(0.5, 3, n))
    b = g.box_corners(rng.normal(size=(n, 2)) * 4, rng.uniform(-4, 4, n), rng.uniform(0.5, 12, n), rng.uniform(0.5, 3, n))
    c = rng.integers(-4, 4, (n, 2)).astype(float)
    size = rng.integers(1, 4, (n, 2)).astype(float)
    ia = g.box_corners(c, np.zeros(n), size[:, 0], size[:, 1])
    ib = g.box_corners(c + rng.integers(-3, 4, (n, 2)), np.zeros(n), size[::-1, 0], size[::-1, 1])
    for x, y in ((a, b), (ia, ib)):
        got = g.paired_boxes_overlap(x, y)
        np.testing.assert_array_equal(got, g.convex_overlap(x, y))
        assert 0.1 < got.mean() < 0.9
        np.testing.assert_array_equal(g.paired_boxes_overlap(x.reshape(20, 20, 4, 2), y.reshape(20, 20, 4, 2)),
                                      got.reshape(20, 20))  # any leading shape
    assert g.paired_boxes_overlap(np.zeros((0, 4, 2)), np.zeros((0, 4, 2))).shape == (0,)
