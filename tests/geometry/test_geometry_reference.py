"""The vectorised geometry helpers equal their straightforward (earlier) implementations
bit for bit: recorded episodes depend on these roundings (tests/environment)."""

import numpy as np
import pytest

from coopdrive import geometry as g
from coopdrive.geometry.frames import EPS, cross2


def _box_corners_reference(center, heading, length, width):
    """One corner at a time, as box_corners was first written."""
    center = np.asarray(center, dtype=np.float64).reshape(-1, 2)
    heading = np.asarray(heading, dtype=np.float64).reshape(-1)
    hl, hw = np.asarray(length, dtype=np.float64).reshape(-1) / 2, np.asarray(width, dtype=np.float64).reshape(-1) / 2
    c, s = np.cos(heading), np.sin(heading)
    out = np.empty((len(center), 4, 2))
    fx, fy, lx, ly = c * hl, s * hl, -s * hw, c * hw
    for k, (a, b) in enumerate(((1, 1), (-1, 1), (-1, -1), (1, -1))):
        out[:, k, 0] = center[:, 0] + a * fx + b * lx
        out[:, k, 1] = center[:, 1] + a * fy + b * ly
    return out


def _project_reference(xy, points, arclength):
    xy = np.asarray(xy, dtype=np.float64)
    flat = xy.reshape(-1, 2)
    a, b = points[:-1], points[1:]
    ab = b - a
    len2 = np.maximum((ab ** 2).sum(-1), 1e-12)
    u = np.clip(((flat[:, None] - a[None]) * ab[None]).sum(-1) / len2[None], 0.0, 1.0)
    foot = a[None] + u[..., None] * ab[None]
    d = np.hypot(*(flat[:, None] - foot).transpose(2, 0, 1))
    j = np.argmin(d, axis=1)
    rows = np.arange(len(flat))
    s = arclength[j] + u[rows, j] * np.sqrt(len2[j])
    cross = ab[j, 0] * (flat[:, 1] - a[j, 1]) - ab[j, 1] * (flat[:, 0] - a[j, 0])
    return s.reshape(xy.shape[:-1]), (np.sign(cross) * d[rows, j]).reshape(xy.shape[:-1])


def _interp_reference(points, arclength, s):
    s = np.clip(np.asarray(s, dtype=np.float64), arclength[0], arclength[-1])
    x, y = np.interp(s, arclength, points[:, 0]), np.interp(s, arclength, points[:, 1])
    k = np.clip(np.searchsorted(arclength, s, side="right") - 1, 0, len(points) - 2)
    d = points[k + 1] - points[k]
    return np.stack([x, y], axis=-1), np.arctan2(d[..., 1], d[..., 0])


def _hits_reference(p0, d, q0, q1, segment):
    """segment_hits (segment=True) / ray_hits as first written: an explicit parallel mask."""
    q0 = np.asarray(q0, dtype=np.float64)[None]
    e = np.asarray(q1, dtype=np.float64)[None] - q0
    denom = cross2(d, e)
    rel = q0 - p0
    ok = np.abs(denom) > EPS
    safe = np.where(ok, denom, 1.0)
    t, u = cross2(rel, e) / safe, cross2(rel, d) / safe
    valid = ok & (t >= 0.0) & (u >= 0.0) & (u <= 1.0) & ((t <= 1.0) if segment else True)
    return np.where(valid, t, np.inf)


def _same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape
    assert a.tobytes() == b.tobytes()  # bit for bit, signs of zeros included


@pytest.mark.parametrize("n", [0, 1, 7, 300])
def test_box_corners_equal_the_corner_by_corner_reference(n):
    rng = np.random.default_rng(n)
    args = (rng.normal(scale=100.0, size=(n, 2)), rng.uniform(-10.0, 10.0, n), rng.uniform(0.1, 20.0, n),
            rng.uniform(0.1, 5.0, n))
    _same(g.box_corners(*args), _box_corners_reference(*args))


def test_box_corners_of_one_box_and_of_scalars_equal_the_reference():
    _same(g.box_corners(np.array([3.0, -2.0]), 0.7, 4.5, 1.9), _box_corners_reference(np.array([3.0, -2.0]), 0.7, 4.5, 1.9))
    _same(g.box_corners(np.zeros((3, 2)), np.pi / 2, 2.0, 1.0)[:, 0], np.tile(_box_corners_reference(
        np.zeros(2), np.pi / 2, 2.0, 1.0)[0, 0], (3, 1)))  # one heading for many centres


def _route(rng, n=120):
    """A wiggly polyline with a few repeated points (zero-length segments)."""
    step = rng.normal(size=(n, 2)) + [1.0, 0.0]
    step[rng.integers(0, n, 5)] = 0.0
    points = np.cumsum(step, axis=0)
    return points, g.polyline_arclength(points)


@pytest.mark.parametrize("seed", range(4))
def test_projection_with_and_without_kept_segments_equals_the_reference(seed):
    rng = np.random.default_rng(seed)
    points, s = _route(rng)
    segments = g.polyline_segments(points)
    xy = np.concatenate([points + rng.normal(scale=2.0, size=points.shape), points[:5],  # on vertices
                         [[-50.0, 3.0], [500.0, -7.0]]])  # beyond both ends
    for query in (xy, xy[0], xy[:1], xy[:12].reshape(3, 4, 2)):  # many, one (0-d), (1, 2), (3, 4, 2)
        expected = _project_reference(query, points, s)
        for got in (g.project_on_polyline(query, points, s), g.project_on_polyline(query, points, s, segments)):
            _same(got[0], expected[0])
            _same(got[1], expected[1])


@pytest.mark.parametrize("seed", range(4))
def test_poses_with_and_without_kept_segments_equal_the_reference(seed):
    rng = np.random.default_rng(seed)
    points, s = _route(rng)
    segments = g.polyline_segments(points)
    at = np.concatenate([rng.uniform(-10.0, s[-1] + 10.0, 50), s[:10], [s[-1], 0.0, -0.0]])
    for query in (at, at[3], at.reshape(-1, 3)[:4]):
        expected = _interp_reference(points, s, query)
        for got in (g.interp_polyline(points, s, query), g.interp_polyline(points, s, query, segments)):
            _same(got[0], expected[0])
            _same(got[1], expected[1])


def test_segment_and_ray_hits_equal_the_masked_reference_including_parallel_and_touching():
    rng = np.random.default_rng(3)
    q0 = rng.uniform(-10.0, 10.0, (30, 2))
    q1 = np.concatenate([q0[:20] + rng.normal(size=(20, 2)), q0[20:] + [[1.0, 0.0]]])  # 10 horizontal walls
    p0 = np.concatenate([rng.uniform(-10.0, 10.0, (40, 2)), np.zeros((5, 2))])
    p1 = np.concatenate([rng.uniform(-10.0, 10.0, (40, 2)), q0[:3], [[5.0, 0.0], [0.0, 0.0]]])  # ends on walls; parallel
    t = g.segment_hits(p0, p1, q0, q1)
    _same(t, _hits_reference(p0[:, None], (p1 - p0)[:, None], q0, q1, segment=True))
    assert np.isfinite(t).any() and np.isinf(t).any()
    origin, direction = np.array([0.5, -0.25]), p1 - p0
    s = g.ray_hits(origin, direction, q0, q1)
    _same(s, _hits_reference(origin.reshape(1, 1, 2), direction[:, None], q0, q1, segment=False))


def _paired_overlap_reference(corners_a, corners_b):
    """paired_boxes_overlap as written before its one-buffer layout and few-pair path:
    the stacked boxes, each corner's projections, elementwise extremes."""
    pts = np.stack([np.asarray(corners_a, dtype=np.float64), np.asarray(corners_b, dtype=np.float64)])
    x, y = pts[..., 0], pts[..., 1]
    ex, ey = x[..., 0:2] - x[..., 1:3], y[..., 0:2] - y[..., 1:3]
    norm = np.maximum(np.sqrt(ex * ex + ey * ey), EPS)
    ux = np.concatenate([ex[0] / norm[0], ex[1] / norm[1]], axis=-1)
    uy = np.concatenate([ey[0] / norm[0], ey[1] / norm[1]], axis=-1)
    p = [ux * x[..., c:c + 1] + uy * y[..., c:c + 1] for c in range(4)]
    hi = np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3]))
    lo = np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3]))
    separated = (hi[0] < lo[1]) | (hi[1] < lo[0])
    return ~(separated[..., 0] | separated[..., 1] | separated[..., 2] | separated[..., 3])


def _box_pairs(rng, m):
    """m pairs of vehicle-sized boxes, near each other: about half overlap."""
    def boxes():
        return g.box_corners(rng.normal(scale=2.0, size=(m, 2)), rng.uniform(-np.pi, np.pi, m),
                             rng.uniform(0.5, 6.0, m), rng.uniform(0.3, 2.5, m))
    return boxes(), boxes()


@pytest.mark.parametrize("m", [0, 1, 2, 3, 4, 50])  # the few-pair path in Python floats and the batched one
def test_paired_overlap_equals_the_stacked_reference(m):
    rng = np.random.default_rng(m)
    hits = []
    for _ in range(40):
        a, b = _box_pairs(rng, m)
        _same(g.paired_boxes_overlap(a, b), _paired_overlap_reference(a, b))
        hits.extend(g.paired_boxes_overlap(a, b).tolist())
    if m:
        assert 0.1 < np.mean(hits) < 0.9  # both answers are tested


def test_paired_overlap_edge_cases_equal_the_reference():
    square = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    touching = [square + [2.0, 0.0], square + [2.0, 2.0], square + [0.0, 2.0 + 1e-9],  # edge, corner, a hair apart
                square + [2.0 - 1e-12, 0.3], square * 1e-7 + [1.0, 1.0]]  # nearly touching; tiny box on a corner
    point = np.zeros((4, 2)) + [1.0, 0.0]  # a zero-size box (no axis longer than EPS) on an edge
    sliver = np.array([[2.0, 1e-13], [-2.0, 1e-13], [-2.0, 0.0], [2.0, 0.0]])  # one edge below EPS
    others = np.array(touching + [point, sliver, square])
    for k in range(len(others)):
        for a, b in ((square, others[k]), (others[k], square), (others[k], others[k])):
            for m in (1, 3, 4):  # one pair, the largest few-pair batch, the batched test
                _same(g.paired_boxes_overlap(np.repeat(a[None], m, 0), np.repeat(b[None], m, 0)),
                      _paired_overlap_reference(np.repeat(a[None], m, 0), np.repeat(b[None], m, 0)))
    expected = [True, True, False, True, True, True, True, True]
    np.testing.assert_array_equal(g.paired_boxes_overlap(np.repeat(square[None], len(others), 0), others), expected)
    # non-finite or huge corners leave the few-pair path: NaN answers as the batched test does
    nan_box = square.copy()
    nan_box[2] = np.nan
    with np.errstate(invalid="ignore", over="ignore"):
        for bad in (nan_box, square + [np.inf, 0.0], square * 1e200, square * 1e200 + [3e200, 0.0]):
            for a, b in ((bad, square), (square, bad), (bad, bad)):
                _same(g.paired_boxes_overlap(a[None], b[None]), _paired_overlap_reference(a[None], b[None]))
                _same(g.paired_boxes_overlap(a, b), _paired_overlap_reference(a, b))  # no leading axis: a 0-d answer
    rng = np.random.default_rng(11)
    a, b = _box_pairs(rng, 12)
    for shape in ((3, 4), (1, 2), (2, 1, 1)):  # leading axes of any shape, few pairs and many
        m = int(np.prod(shape))
        _same(g.paired_boxes_overlap(a[:m].reshape(shape + (4, 2)), b[:m].reshape(shape + (4, 2))),
              _paired_overlap_reference(a[:m].reshape(shape + (4, 2)), b[:m].reshape(shape + (4, 2))))
    assert g.paired_boxes_overlap(np.zeros((0, 3, 4, 2)), np.zeros((0, 3, 4, 2))).shape == (0, 3)


@pytest.mark.parametrize("seed", range(3))
def test_one_point_projection_on_short_and_degenerate_polylines_equals_the_reference(seed):
    """The one-point path (kept segments or not) on plans as short as the pursuit's, with
    repeated points, and points on vertices, on segments and beyond both ends."""
    rng = np.random.default_rng(seed)
    for n in (2, 3, 7):
        points = np.cumsum(rng.normal(size=(n, 2)) + [1.0, 0.0], axis=0)
        for repeat in (False, True):
            p = np.vstack([points[:1], points]) if repeat else points
            if repeat and n > 2:
                p = np.vstack([p, p[-1:]])  # repeated at both ends
            s = g.polyline_arclength(p)
            segments = g.polyline_segments(p)
            queries = np.concatenate([p, 0.5 * (p[:-1] + p[1:]), p + rng.normal(scale=1.5, size=p.shape),
                                      [p[0] - [20.0, 1.0], p[-1] + [20.0, -1.0]]])
            for q in queries:
                expected = _project_reference(q, p, s)
                for got in (g.project_on_polyline(q, p, s), g.project_on_polyline(q, p, s, segments),
                            g.project_on_polyline(q[None], p, s, segments)):
                    _same(got[0], expected[0].reshape(got[0].shape))
                    _same(got[1], expected[1].reshape(got[1].shape))
    zero = g.polyline_segments(np.zeros((3, 2)))  # all points the same: every segment clamps to 1e-12
    for segments in (None, zero):
        got = g.project_on_polyline(np.array([1.0, -1.0]), np.zeros((3, 2)), np.zeros(3), segments)
        expected = _project_reference(np.array([1.0, -1.0]), np.zeros((3, 2)), np.zeros(3))
        _same(got[0], expected[0])
        _same(got[1], expected[1])
    nan_point = np.array([np.nan, 0.0])  # NaN stays NaN, as np.sign keeps it
    p = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]])
    for got, want in zip(g.project_on_polyline(nan_point, p, g.polyline_arclength(p), g.polyline_segments(p)),
                         _project_reference(nan_point, p, g.polyline_arclength(p))):
        _same(got, want)


def test_polyline_set_poses_of_any_shape_equal_interp_polyline():
    """PolylineSet.pose_at's per-row tables on s of 1 and 3 axes, two-point polylines,
    one standing still (all points equal), arc lengths before, on and past both ends."""
    rng = np.random.default_rng(12)
    polys = [np.array([[0.0, 0.0], [3.0, 4.0]]), np.array([[2.0, 2.0], [2.0, 2.0], [2.0, 2.0]]),
             np.cumsum(rng.normal(size=(40, 2)), axis=0)]
    polys = [(p, g.polyline_arclength(p)) for p in polys]
    ps = g.PolylineSet(polys)
    rows = np.array([0, 2, 1, 2, 0])
    ends = np.array([a[-1] for _, a in polys])[rows]
    for s in (np.array([-1.0, 0.0, 0.0, ends[3] + 5.0, 5.0]),  # (N,): before, at, past the ends
              rng.uniform(-0.5, 1.5, (5, 2, 3)) * ends[:, None, None]):
        xy, h = ps.pose_at(rows, s)
        for k, r in enumerate(rows):
            want_xy, want_h = g.interp_polyline(*polys[r], s[k])
            _same(xy[k], want_xy)
            _same(h[k], want_h)
    xy, h = ps.pose_at(np.zeros(0, dtype=np.int64), np.zeros((0, 4)))
    assert xy.shape == (0, 4, 2) and h.shape == (0, 4)


@pytest.mark.parametrize("seed", range(3))
def test_pose_at_one_arc_length_equals_the_reference(seed):
    """interp_polyline's one-arc-length path (kept segments, a 0-d s) against the batched
    reference: on samples, between them, past both ends, signed zeros, repeated points;
    NaN keeps the batched path."""
    rng = np.random.default_rng(seed)
    points, s = _route(rng, 60)
    segments = g.polyline_segments(points)
    at = np.concatenate([rng.uniform(-5.0, s[-1] + 5.0, 40), s, [0.0, -0.0, s[-1], np.nextafter(s[-1], 0.0), np.nan]])
    for v in at:
        for query in (v, np.float64(v), np.array(v)):
            got, want = g.interp_polyline(points, s, query, segments), _interp_reference(points, s, query)
            _same(got[0], want[0])
            _same(got[1], want[1])
            assert type(got[1]) is type(g.interp_polyline(points, s, np.array([v]), segments)[1][0])
    # a non-finite point: np.interp's fallbacks from the other end of the segment
    wild = np.array([[0.0, 0.0], [1.0, np.inf], [2.0, 1.0], [2.0, 1.0], [3.0, 5.0]])
    arc = np.array([0.0, 1.0, 2.0, 2.0, 3.0])
    segments = g.polyline_segments(wild)
    with np.errstate(invalid="ignore"):
        for v in (0.25, 1.0, 1.5, 2.0, 2.5):
            got, want = g.interp_polyline(wild, arc, v, segments), _interp_reference(wild, arc, v)
            _same(got[0], want[0])
            _same(got[1], want[1])
