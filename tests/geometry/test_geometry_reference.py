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
