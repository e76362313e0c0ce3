"""Oriented boxes and convex polygons: corners, overlap tests, areas, IoU.

A box is an oriented rectangle (centre, heading, length, width) given by its 4 corners,
counter-clockwise from the front-left: front-left, rear-left, rear-right, front-right
(the order of :meth:`coopdrive.sim.truth.Snapshot.corners`). Polygons are convex and
counter-clockwise, world frame. Everything works on batches: a frame's collision,
sensing and metric work is a handful of numpy calls, never a Python loop over pairs.
"""

from __future__ import annotations

import math

import numpy as np

from coopdrive.geometry.frames import EPS, cross2


# The 4 corners (front-left, rear-left, rear-right, front-right) as signed offsets from
# the centre: +-(cos, sin) * half-length along the heading, then +-(sin, cos) * half-width
# with the x sign flipped, since the left vector is (-sin, cos). Multiplying by +-1 is exact.
_CORNER_FORWARD_SIGN = np.array([[1.0], [-1.0], [-1.0], [1.0]])  # (4, 1)
_CORNER_LEFT_SIGN = np.array([[-1.0, 1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, -1.0]])  # (4, 2)


def box_corners(center: np.ndarray, heading: np.ndarray, length: np.ndarray, width: np.ndarray) -> np.ndarray:
    """(N, 4, 2) corners [m] of N boxes, counter-clockwise from the front-left.

    ``center`` (N, 2) [m], ``heading`` (N,) [rad], ``length`` and ``width`` (N,) [m].
    The left vector is (-sin, cos) of the heading, not the cos and sin of heading + pi/2:
    the recorded episodes (tests/environment) depend on exactly these roundings. Each
    corner is ``(centre + sign * forward) + sign * left``, added in that order (the signs
    are exact), whatever the batch size: one box or a thousand cost about the same handful
    of numpy calls, which matters because most callers pass a few boxes per frame.
    """
    center = np.asarray(center, dtype=np.float64).reshape(-1, 1, 2)
    heading = np.asarray(heading, dtype=np.float64).reshape(-1)
    trig = np.empty((2, len(heading)))  # rows: cos and sin of each heading (contiguous, as np.cos(heading))
    np.cos(heading, out=trig[0])
    np.sin(heading, out=trig[1])
    hl = np.asarray(length, dtype=np.float64).reshape(-1, 1) / 2
    hw = np.asarray(width, dtype=np.float64).reshape(-1, 1) / 2
    forward = (trig.T * hl)[:, None, :]  # (N, 1, 2): (cos, sin) * half-length
    left = (trig[::-1].T * hw)[:, None, :]  # (N, 1, 2): (sin, cos) * half-width
    return center + _CORNER_FORWARD_SIGN * forward + _CORNER_LEFT_SIGN * left


def paired_boxes_overlap(corners_a: np.ndarray, corners_b: np.ndarray) -> np.ndarray:
    """(...) bool: does box a[...] overlap box b[...]? Both (..., 4, 2), already paired
    up (no all-pairs matrix is built). Separating-axis test on the 4 edge directions;
    touching boxes (zero-area contact) count as overlapping, as a collision check wants.

    The corners are laid out (corner, x/y, box a/b, pair) in one buffer, so that each
    step is one numpy call over every pair, both boxes and all axes, and the extremes
    over the 4 corners are reductions over the leading axis (numpy reduces a length-4
    last axis slowly, and a right-of-way check tests thousands of pairs at once). Most
    calls test a handful of pairs: the number of numpy calls is the cost, not the size.
    Every projection is ``ux * x + uy * y`` with ``u = edge / max(|edge|, EPS)``.
    """
    a = np.asarray(corners_a, dtype=np.float64)
    lead = a.shape[:-2]
    pairs = a[..., 0, 0].size
    if 0 < pairs <= _FEW_PAIRS:
        flat_a = a.reshape(pairs, 8).tolist()
        flat_b = np.asarray(corners_b, dtype=np.float64).reshape(pairs, 8).tolist()
        values = [v for box in flat_a + flat_b for v in box]
        # finite and far from overflow: then no projection is NaN, and Python's max/min
        # pick the same extremes as np.maximum/np.minimum (which NaN would tell apart)
        if math.isfinite(sum(values)) and -_SAFE_M < min(values) and max(values) < _SAFE_M:
            return np.array([_pair_overlaps(pa, pb) for pa, pb in zip(flat_a, flat_b)], dtype=bool).reshape(lead)
    pts = np.empty((4, 2, 2, pairs))  # (corner, x/y, box a/b, pair)
    pts[:, :, 0] = a.reshape(-1, 4, 2).transpose(1, 2, 0)
    pts[:, :, 1] = np.asarray(corners_b, dtype=np.float64).reshape(-1, 4, 2).transpose(1, 2, 0)
    edge = pts[0:2] - pts[1:3]  # (2 edges c0 - c1 and c1 - c2, x/y, box, pair)
    sq = edge * edge
    norm = np.sqrt(sq[:, 0] + sq[:, 1])  # np.linalg.norm's own sum of squares
    axes = edge / np.maximum(norm, EPS, out=norm)[:, None]  # unit axes (edge, x/y, box, pair)
    # projections (corner, edge, axis's box, corner's box, pair)
    proj = axes[None, :, 0, :, None] * pts[:, None, None, 0] + axes[None, :, 1, :, None] * pts[:, None, None, 1]
    hi = np.maximum.reduce(proj, axis=0)  # (edge, axis's box, corner's box, pair)
    lo = np.minimum.reduce(proj, axis=0)
    separated = (hi[:, :, 0] < lo[:, :, 1]) | (hi[:, :, 1] < lo[:, :, 0])  # (edge, axis's box, pair)
    return ~np.logical_or.reduce(separated.reshape(4, -1), axis=0).reshape(lead)


_FEW_PAIRS = 3  # up to this many pairs, Python floats beat the dozens of numpy calls of the batched test
_SAFE_M = 1e150  # [m] |corner coordinates| below this cannot overflow a projection


def _pair_overlaps(a: list[float], b: list[float]) -> bool:
    """:func:`paired_boxes_overlap` of one pair of boxes, each its 4 corners flattened to
    8 finite floats (x0, y0, ..., x3, y3) [m]: the same IEEE operations per axis and
    projection, in Python floats (sqrt is correctly rounded in both), stopping at the
    first separating axis (the batched test's answer: any separating axis separates)."""
    ax0, ay0, ax1, ay1, ax2, ay2, ax3, ay3 = a
    bx0, by0, bx1, by1, bx2, by2, bx3, by3 = b
    for box in (a, b):
        for ex, ey in ((box[0] - box[2], box[1] - box[3]), (box[2] - box[4], box[3] - box[5])):
            norm = math.sqrt(ex * ex + ey * ey)
            if norm < EPS:  # np.maximum(norm, EPS); norm is never NaN here
                norm = EPS
            ux, uy = ex / norm, ey / norm
            pa = (ux * ax0 + uy * ay0, ux * ax1 + uy * ay1, ux * ax2 + uy * ay2, ux * ax3 + uy * ay3)
            pb = (ux * bx0 + uy * by0, ux * bx1 + uy * by1, ux * bx2 + uy * by2, ux * bx3 + uy * by3)
            if max(pa) < min(pb) or max(pb) < min(pa):
                return False
    return True


def boxes_overlap(corners_a: np.ndarray, corners_b: np.ndarray) -> np.ndarray:
    """(A, B) bool: do boxes a_i and b_j overlap? :func:`paired_boxes_overlap` on all pairs."""
    a = np.asarray(corners_a, dtype=np.float64)[:, None]  # (A, 1, 4, 2)
    b = np.asarray(corners_b, dtype=np.float64)[None]  # (1, B, 4, 2)
    return paired_boxes_overlap(*np.broadcast_arrays(a, b))


def _edge_normals(poly: np.ndarray) -> np.ndarray:
    """(..., V, 2) polygon vertices -> (..., V, 2) edge normals (not normalised)."""
    edges = np.roll(poly, -1, axis=-2) - poly
    return np.stack([-edges[..., 1], edges[..., 0]], axis=-1)


def convex_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Separating-axis test between batches of convex polygons of any vertex count.

    ``a`` (..., Va, 2) and ``b`` (..., Vb, 2) broadcast over their leading axes; returns a
    bool array of the broadcast leading shape, True where the two polygons overlap
    (touching counts as overlapping). Boxes (4 vertices, opposite edges parallel) need
    only two axes each, which halves the work for the common case.
    """
    na, nb = _edge_normals(a), _edge_normals(b)
    if a.shape[-2] == 4:
        na = na[..., :2, :]
    if b.shape[-2] == 4:
        nb = nb[..., :2, :]
    lead = np.broadcast_shapes(a.shape[:-2], b.shape[:-2])
    axes = np.concatenate([np.broadcast_to(na, lead + na.shape[-2:]), np.broadcast_to(nb, lead + nb.shape[-2:])], axis=-2)  # (..., K, 2)
    ax, ay = axes[..., :, None, 0], axes[..., :, None, 1]  # (..., K, 1)
    pa = ax * a[..., None, :, 0] + ay * a[..., None, :, 1]  # (..., K, Va)
    pb = ax * b[..., None, :, 0] + ay * b[..., None, :, 1]  # (..., K, Vb)
    separated = (pa.max(-1) < pb.min(-1)) | (pb.max(-1) < pa.min(-1))  # (..., K)
    return ~separated.any(-1)


def points_in_convex(points: np.ndarray, poly: np.ndarray, tolerance: float = 0.0) -> np.ndarray:
    """(..., P) bool: points (..., P, 2) inside or on the edge of counter-clockwise convex
    polygons (..., V, 2); a point up to ``tolerance`` [m^2 of cross product] outside an
    edge still counts (intersection areas use a hair of it against rounding)."""
    edges = np.roll(poly, -1, axis=-2) - poly  # (..., V, 2)
    rel = points[..., :, None, :] - poly[..., None, :, :]  # (..., P, V, 2)
    return (cross2(edges[..., None, :, :], rel) >= -tolerance).all(-1)


def polygon_area(polygon: np.ndarray) -> np.ndarray:
    """(...) signed area of (..., V, 2) polygons [m^2]; positive when counter-clockwise."""
    p = np.asarray(polygon, dtype=np.float64)
    return 0.5 * cross2(p, np.roll(p, -1, axis=-2)).sum(-1)


def box_intersection_area(corners_a: np.ndarray, corners_b: np.ndarray) -> np.ndarray:
    """(A, B) area of the intersection of boxes a_i and b_j [m^2].

    The intersection of two convex polygons is the convex hull of (corners of each
    inside the other) and (edge-edge crossings); those 4 + 4 + 16 candidates are sorted
    by angle around their centroid and summed with the shoelace formula, all pairs at once.
    """
    a = np.asarray(corners_a, dtype=np.float64)[:, None]  # (A, 1, 4, 2)
    b = np.asarray(corners_b, dtype=np.float64)[None]  # (1, B, 4, 2)
    shape = (a.shape[0], b.shape[1])
    a, b = np.broadcast_to(a, shape + (4, 2)), np.broadcast_to(b, shape + (4, 2))
    a_in_b = points_in_convex(a, b, tolerance=1e-9)  # (A, B, 4)
    b_in_a = points_in_convex(b, a, tolerance=1e-9)
    da = np.roll(a, -1, axis=-2) - a  # (A, B, 4, 2) edges of a
    db = np.roll(b, -1, axis=-2) - b
    denom = cross2(da[..., :, None, :], db[..., None, :, :])  # (A, B, 4, 4)
    rel = b[..., None, :, :] - a[..., :, None, :]  # (A, B, 4, 4, 2)
    safe = np.where(np.abs(denom) > EPS, denom, 1.0)
    t = cross2(rel, db[..., None, :, :]) / safe  # along a's edge
    u = cross2(rel, da[..., :, None, :]) / safe  # along b's edge
    hit = (np.abs(denom) > EPS) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    crossing = a[..., :, None, :] + t[..., None] * da[..., :, None, :]  # (A, B, 4, 4, 2)
    pts = np.concatenate([a, b, crossing.reshape(shape + (16, 2))], axis=-2)  # (A, B, 24, 2)
    valid = np.concatenate([a_in_b, b_in_a, hit.reshape(shape + (16,))], axis=-1)  # (A, B, 24)
    count = valid.sum(-1)
    centroid = (pts * valid[..., None]).sum(-2) / np.maximum(count, 1)[..., None]
    rel_c = pts - centroid[..., None, :]
    angle = np.where(valid, np.arctan2(rel_c[..., 1], rel_c[..., 0]), np.inf)
    order = np.argsort(angle, axis=-1)
    pts = np.take_along_axis(pts, order[..., None], axis=-2)
    ok = np.take_along_axis(valid, order, axis=-1)
    # invalid slots sort last; making them copies of the first point adds zero-length edges
    pts = np.where(ok[..., None], pts, pts[..., :1, :])
    area = polygon_area(pts)
    return np.where(count >= 3, np.abs(area), 0.0)


def box_iou(corners_a: np.ndarray, corners_b: np.ndarray, height_a: np.ndarray | None = None,
            height_b: np.ndarray | None = None) -> np.ndarray:
    """(A, B) intersection over union of boxes; bird's-eye, or 3D when heights are given.

    In 3D every box stands on the ground (z from 0 to its height), so the vertical
    overlap of a_i and b_j is min(h_a, h_b).
    """
    inter = box_intersection_area(corners_a, corners_b)
    area_a = np.abs(polygon_area(np.asarray(corners_a, dtype=np.float64)))[:, None]
    area_b = np.abs(polygon_area(np.asarray(corners_b, dtype=np.float64)))[None, :]
    if height_a is None or height_b is None:
        union = area_a + area_b - inter
    else:
        ha = np.asarray(height_a, dtype=np.float64)[:, None]
        hb = np.asarray(height_b, dtype=np.float64)[None, :]
        inter = inter * np.minimum(ha, hb)
        union = area_a * ha + area_b * hb - inter
    return np.where(union > EPS, inter / np.maximum(union, EPS), 0.0)
