"""coopdrive.geometry.polylines: polylines: projection, poses along them, bend speeds."""

import numpy as np

from coopdrive import geometry as g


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
    single_point = g.Polyline(np.array([[2.0, 3.0]]))  # nothing left of the route: straight ahead
    np.testing.assert_allclose(single_point.pose_at(np.array([1.0]))[0], [[3.0, 3.0]])


def test_polyline_set_poses_equal_interp_polyline_bit_for_bit():
    rng = np.random.default_rng(7)
    fast_path = set()  # both of pose_at's branches are tested: no repeated point, and some
    for q in (1, 1, 1, 2, 6):
        polys = []
        for _ in range(q):
            p = np.cumsum(rng.normal(size=(int(rng.integers(2, 200)), 2)) * rng.uniform(0.05, 3.0), axis=0)
            if rng.random() < 0.7:  # repeated points, as a clipped route end has
                k = int(rng.integers(len(p)))
                p = np.vstack([np.insert(p, k, p[k], axis=0), p[-1:], p[-1:]])
            polys.append((p, g.polyline_arclength(p)))
        ps = g.PolylineSet(polys)
        assert len(ps) == q
        fast_path.add(ps.all_finite)
        for n in (0, 1, 13):
            rows = rng.integers(0, q, n)
            ends = np.array([a[-1] for _, a in polys])[rows]
            s = rng.uniform(-0.3, 1.3, (n, 5)) * ends[:, None]  # past both ends too
            if n:
                s[:, 0], s[:, 1] = ends, [polys[r][1][int(rng.integers(len(polys[r][1])))] for r in rows]
            xy, h = ps.pose_at(rows, s)
            assert xy.shape == (n, 5, 2) and h.shape == (n, 5)
            for k, r in enumerate(rows):
                want_xy, want_h = g.interp_polyline(*polys[r], s[k])
                np.testing.assert_array_equal(xy[k], want_xy)
                np.testing.assert_array_equal(h[k], want_h)
    assert fast_path == {True, False}
