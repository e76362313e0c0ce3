"""Vectorised planar shape tests the simulator needs every frame.

Boxes are oriented rectangles (centre, heading, length, width); polygons are convex,
counter-clockwise, world frame. Everything works on batches so that one frame's
collision and sight-line work is a handful of numpy calls, not a Python loop over
pairs.
"""

from __future__ import annotations

import numpy as np


def box_corners(center: np.ndarray, heading: np.ndarray, length: np.ndarray, width: np.ndarray) -> np.ndarray:
    """(N, 4, 2) corners [m] of N boxes, counter-clockwise from front-left."""
    center = np.asarray(center, dtype=np.float64).reshape(-1, 2)
    heading = np.asarray(heading, dtype=np.float64).reshape(-1)
    hl = np.asarray(length, dtype=np.float64).reshape(-1) / 2
    hw = np.asarray(width, dtype=np.float64).reshape(-1) / 2
    c, s = np.cos(heading), np.sin(heading)
    out = np.empty((len(center), 4, 2))
    fx, fy, lx, ly = c * hl, s * hl, -s * hw, c * hw  # half-length forward, half-width left
    for k, (a, b) in enumerate(((1, 1), (-1, 1), (-1, -1), (1, -1))):
        out[:, k, 0] = center[:, 0] + a * fx + b * lx
        out[:, k, 1] = center[:, 1] + a * fy + b * ly
    return out


def _edge_normals(poly: np.ndarray) -> np.ndarray:
    """(..., V, 2) polygon vertices -> (..., V, 2) edge normals (not normalised)."""
    edges = np.roll(poly, -1, axis=-2) - poly
    return np.stack([-edges[..., 1], edges[..., 0]], axis=-1)


def convex_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Separating-axis test between batches of convex polygons.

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


def boxes_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Separating-axis test between two equally long batches of boxes: (K, 4, 2) each
    (corners in :func:`box_corners` order) -> (K,) bool. Four axes: two edges per box."""
    axes = np.stack([a[:, 1] - a[:, 0], a[:, 2] - a[:, 1], b[:, 1] - b[:, 0], b[:, 2] - b[:, 1]], axis=1)  # (K, 4, 2)
    pa = np.einsum("kad,kvd->kav", axes, a)  # (K, 4 axes, 4 vertices)
    pb = np.einsum("kad,kvd->kav", axes, b)
    separated = (pa.max(-1) < pb.min(-1)) | (pb.max(-1) < pa.min(-1))
    return ~separated.any(-1)


def points_in_convex(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(P, 2) points, (V, 2) counter-clockwise convex polygon -> (P,) bool, inside or on the edge."""
    edges = np.roll(poly, -1, axis=0) - poly  # (V, 2)
    rel = points[:, None, :] - poly[None, :, :]  # (P, V, 2)
    cross = edges[None, :, 0] * rel[..., 1] - edges[None, :, 1] * rel[..., 0]  # (P, V)
    return (cross >= 0).all(-1)


def segments_hit_polygons(
    start: np.ndarray, end: np.ndarray, edges_a: np.ndarray, edges_b: np.ndarray
) -> np.ndarray:
    """Whether each segment crosses any polygon edge.

    ``start``/``end``: (S, 2) segment endpoints; ``edges_a``/``edges_b``: (E, 2) endpoints
    of all polygon edges stacked. Returns (S, E) bool: segment s properly crosses edge e.
    A segment that lies entirely inside a polygon crosses no edge; sight lines in this
    project start and end outside occluders, so the edge test is the sight test.
    """
    d = (end - start)[:, None, :]  # (S, 1, 2)
    e = (edges_b - edges_a)[None, :, :]  # (1, E, 2)
    w = edges_a[None, :, :] - start[:, None, :]  # (S, E, 2)
    denom = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]  # (S, E)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / denom  # along the segment
        u = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / denom  # along the edge
    return (denom != 0) & (t > 0) & (t < 1) & (u >= 0) & (u <= 1)


def polygon_edges(polygons: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stack the edges of several polygons: (E, 2) starts, (E, 2) ends, (E,) polygon index."""
    if not polygons:
        empty = np.zeros((0, 2))
        return empty, empty, np.zeros(0, dtype=np.int64)
    starts = np.concatenate([p for p in polygons])
    ends = np.concatenate([np.roll(p, -1, axis=0) for p in polygons])
    owner = np.concatenate([np.full(len(p), i, dtype=np.int64) for i, p in enumerate(polygons)])
    return starts, ends, owner


def polyline_arclength(points: np.ndarray) -> np.ndarray:
    """(P, 2) polyline -> (P,) cumulative arc length [m] from the first point."""
    seg = np.hypot(*np.diff(points, axis=0).T)
    return np.concatenate([[0.0], np.cumsum(seg)])


def project_on_polyline(point: np.ndarray, points: np.ndarray, arclength: np.ndarray) -> tuple[float, float]:
    """Arc length [m] of the closest point of a polyline to ``point``, and the signed
    lateral offset [m] (positive to the left of the direction of travel)."""
    a, b = points[:-1], points[1:]
    ab = b - a
    len2 = np.maximum((ab * ab).sum(-1), 1e-12)
    t = np.clip(((point - a) * ab).sum(-1) / len2, 0.0, 1.0)
    foot = a + t[:, None] * ab
    dist2 = ((point - foot) ** 2).sum(-1)
    k = int(np.argmin(dist2))
    s = float(arclength[k] + t[k] * np.sqrt(len2[k]))
    cross = ab[k, 0] * (point[1] - a[k, 1]) - ab[k, 1] * (point[0] - a[k, 0])
    return s, float(np.sign(cross) * np.sqrt(dist2[k]))


def interp_polyline(points: np.ndarray, arclength: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (..., 2) [m] and headings (...) [rad] at arc lengths ``s`` (clamped to the ends)."""
    s = np.clip(np.asarray(s, dtype=np.float64), arclength[0], arclength[-1])
    x = np.interp(s, arclength, points[:, 0])
    y = np.interp(s, arclength, points[:, 1])
    k = np.clip(np.searchsorted(arclength, s, side="right") - 1, 0, len(points) - 2)
    d = points[k + 1] - points[k]
    return np.stack([x, y], axis=-1), np.arctan2(d[..., 1], d[..., 0])
