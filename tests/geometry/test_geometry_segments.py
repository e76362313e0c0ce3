"""coopdrive.geometry.segments: segments, rays and simple polygons."""

import numpy as np
import pytest

from coopdrive import geometry as g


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
    boxes = g.box_corners(np.array([[0.0, 0.0], [5.0, 0.0]]), np.zeros(2), np.full(2, 4.0), np.full(2, 2.0))
    s, e, owner = g.polygon_edges([boxes[0], boxes[1]])
    assert s.shape == (8, 2) and e.shape == (8, 2)
    np.testing.assert_array_equal(owner, [0, 0, 0, 0, 1, 1, 1, 1])
    np.testing.assert_allclose(e[3], s[0])  # closed
