"""Vectorised plane geometry shared by the sensors, the tracker and the metrics.

Conventions (DESIGN.md): the world frame is x east, y north [m], headings counter-
clockwise from +x [rad]; an ego frame has x forward, y left, origin at the ego's box
centre. Boxes are oriented rectangles given by their 4 corners, counter-clockwise in
the order of :meth:`coopdrive.sim.truth.Snapshot.corners` (front-left, rear-left,
rear-right, front-right). Every function takes and returns numpy arrays and works on
whole batches at once: per-step sensing is a handful of these calls, never a Python
loop over road users.
"""

from __future__ import annotations

import numpy as np

EPS = 1e-12  # [m^2] cross products below this count as parallel


# --------------------------------------------------------------------------- angles and frames
def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to [-pi, pi) [rad]."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def rotation(angle: np.ndarray | float) -> np.ndarray:
    """(..., 2, 2) rotation matrices turning vectors counter-clockwise by ``angle`` [rad]."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)


def rotate(vectors: np.ndarray, angle: float) -> np.ndarray:
    """(..., 2) vectors turned counter-clockwise by the scalar ``angle`` [rad]."""
    c, s = np.cos(angle), np.sin(angle)
    v = np.asarray(vectors, dtype=np.float64)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


def world_to_frame(points: np.ndarray, origin: np.ndarray, heading: float) -> np.ndarray:
    """(..., 2) world points in the frame at ``origin`` whose x axis points along ``heading``.

    With an ego's position and heading this is the ego frame (x forward, y left).
    """
    return rotate(np.asarray(points, dtype=np.float64) - np.asarray(origin, dtype=np.float64), -heading)


def frame_to_world(points: np.ndarray, origin: np.ndarray, heading: float) -> np.ndarray:
    """Inverse of :func:`world_to_frame`: (..., 2) frame points back in the world frame."""
    return rotate(points, heading) + np.asarray(origin, dtype=np.float64)


def heading_to_frame(heading: np.ndarray, frame_heading: float) -> np.ndarray:
    """World headings [rad] as seen in a frame whose x axis points along ``frame_heading``."""
    return wrap_angle(np.asarray(heading, dtype=np.float64) - frame_heading)


def unit(heading: np.ndarray) -> np.ndarray:
    """(..., 2) unit vectors pointing along ``heading`` [rad]."""
    return np.stack([np.cos(heading), np.sin(heading)], axis=-1)


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z component of the cross product of (..., 2) vectors (broadcasting)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


# --------------------------------------------------------------------------- boxes
def box_corners(center: np.ndarray, heading: np.ndarray, length: np.ndarray,
                width: np.ndarray) -> np.ndarray:
    """(N, 4, 2) corners of oriented boxes, counter-clockwise from the front-left.

    ``center`` (N, 2) [m], ``heading`` (N,) [rad], ``length`` and ``width`` (N,) [m].
    Same order as :meth:`Snapshot.corners`.
    """
    center = np.asarray(center, dtype=np.float64).reshape(-1, 2)
    heading = np.asarray(heading, dtype=np.float64).reshape(-1)
    fwd = unit(heading) * (np.asarray(length, dtype=np.float64).reshape(-1) / 2)[:, None]
    left = unit(heading + np.pi / 2) * (np.asarray(width, dtype=np.float64).reshape(-1) / 2)[:, None]
    return np.stack([center + fwd + left, center - fwd + left,
                     center - fwd - left, center + fwd - left], axis=1)


def _box_axes(corners: np.ndarray) -> np.ndarray:
    """(..., 2, 2) the two edge directions of each box (unit vectors)."""
    e = np.stack([corners[..., 0, :] - corners[..., 1, :], corners[..., 1, :] - corners[..., 2, :]], axis=-2)
    return e / np.maximum(np.linalg.norm(e, axis=-1, keepdims=True), EPS)


def boxes_overlap(corners_a: np.ndarray, corners_b: np.ndarray) -> np.ndarray:
    """(A, B) bool: do boxes a_i and b_j overlap? Separating-axis test on 4 axes.

    Touching boxes (zero-area contact) count as overlapping, which is what a collision
    check wants.
    """
    a = np.asarray(corners_a, dtype=np.float64)[:, None]  # (A, 1, 4, 2)
    b = np.asarray(corners_b, dtype=np.float64)[None]  # (1, B, 4, 2)
    return paired_boxes_overlap(*np.broadcast_arrays(a, b))


def paired_boxes_overlap(corners_a: np.ndarray, corners_b: np.ndarray) -> np.ndarray:
    """(...) bool: does box a[...] overlap box b[...]? Same test as :func:`boxes_overlap`,
    for boxes already paired up (both (..., 4, 2)): no all-pairs matrix is built."""
    a = np.asarray(corners_a, dtype=np.float64)
    b = np.asarray(corners_b, dtype=np.float64)
    axes = np.concatenate([_box_axes(a), _box_axes(b)], axis=-2)  # (..., 4, 2)
    pa = np.einsum("...kd,...cd->...kc", axes, a)  # (..., 4 axes, 4 corners)
    pb = np.einsum("...kd,...cd->...kc", axes, b)
    separated = (pa.max(-1) < pb.min(-1)) | (pb.max(-1) < pa.min(-1))  # (..., 4)
    return ~separated.any(-1)


def polygon_area(polygon: np.ndarray) -> np.ndarray:
    """(...) signed area of (..., V, 2) polygons [m^2]; positive when counter-clockwise."""
    p = np.asarray(polygon, dtype=np.float64)
    return 0.5 * cross2(p, np.roll(p, -1, axis=-2)).sum(-1)


def _inside_convex(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(..., P) bool: points (..., P, 2) inside counter-clockwise convex (..., 4, 2) boxes."""
    edges = np.roll(corners, -1, axis=-2) - corners  # (..., 4, 2)
    rel = points[..., :, None, :] - corners[..., None, :, :]  # (..., P, 4, 2)
    return (cross2(edges[..., None, :, :], rel) >= -1e-9).all(-1)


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
    a_in_b = _inside_convex(a, b)  # (A, B, 4)
    b_in_a = _inside_convex(b, a)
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


# --------------------------------------------------------------------------- segments and polygons
def polygon_edges(polygons: list[np.ndarray] | tuple[np.ndarray, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All closed-polygon edges as (E, 2) starts, (E, 2) ends and (E,) owner index."""
    starts, ends, owner = [], [], []
    for i, poly in enumerate(polygons):
        p = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
        starts.append(p)
        ends.append(np.roll(p, -1, axis=0))
        owner.append(np.full(len(p), i, dtype=np.int64))
    if not starts:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
    return np.concatenate(starts), np.concatenate(ends), np.concatenate(owner)


def segment_hits(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """(R, E) where segment p0_r -> p1_r crosses segment q0_e -> q1_e, as the fraction t
    in [0, 1] along the p segment; ``inf`` where they do not cross (or are parallel).

    The building block of line of sight: rays (sensor -> target points) against the
    edges of occluders and boxes.
    """
    p0 = np.asarray(p0, dtype=np.float64)[:, None]  # (R, 1, 2)
    d = np.asarray(p1, dtype=np.float64)[:, None] - p0
    q0 = np.asarray(q0, dtype=np.float64)[None]  # (1, E, 2)
    e = np.asarray(q1, dtype=np.float64)[None] - q0
    denom = cross2(d, e)  # (R, E)
    rel = q0 - p0
    ok = np.abs(denom) > EPS
    safe = np.where(ok, denom, 1.0)
    t = cross2(rel, e) / safe
    u = cross2(rel, d) / safe
    hit = ok & (t >= 0.0) & (t <= 1.0) & (u >= 0.0) & (u <= 1.0)
    return np.where(hit, t, np.inf)


def segments_intersect(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """(R, E) bool: does segment p0_r -> p1_r cross segment q0_e -> q1_e?"""
    return np.isfinite(segment_hits(p0, p1, q0, q1))


def ray_hits(origin: np.ndarray, direction: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """(R, E) parameter s >= 0 where the ray origin + s * direction_r crosses segment e;
    ``inf`` where it does not. ``origin`` (2,), ``direction`` (R, 2) (not normalised:
    s is in units of the direction's length)."""
    o = np.asarray(origin, dtype=np.float64).reshape(1, 1, 2)
    d = np.asarray(direction, dtype=np.float64)[:, None]  # (R, 1, 2)
    q0 = np.asarray(q0, dtype=np.float64)[None]
    e = np.asarray(q1, dtype=np.float64)[None] - q0
    denom = cross2(d, e)
    rel = q0 - o
    ok = np.abs(denom) > EPS
    safe = np.where(ok, denom, 1.0)
    s = cross2(rel, e) / safe
    u = cross2(rel, d) / safe
    return np.where(ok & (s >= 0.0) & (u >= 0.0) & (u <= 1.0), s, np.inf)


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """(P,) bool: which points lie inside the simple polygon (V, 2) (even-odd rule)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    v = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    a, b = v[None], np.roll(v, -1, axis=0)[None]  # (1, V, 2)
    x, y = pts[:, None, 0], pts[:, None, 1]  # (P, 1)
    straddles = (a[..., 1] > y) != (b[..., 1] > y)  # (P, V)
    dy = np.where(straddles, b[..., 1] - a[..., 1], 1.0)
    x_cross = a[..., 0] + (y - a[..., 1]) * (b[..., 0] - a[..., 0]) / dy
    return ((straddles & (x < x_cross)).sum(-1) % 2) == 1


# --------------------------------------------------------------------------- speed along a path
CURVATURE_BASE_M = 4.0  # [m] arc over which a polyline's heading change gives its curvature
STRAIGHT_MPS = 1e3  # [m/s] a bend allowing this or more is no bend (reported as inf)


def curve_speeds(points: np.ndarray, lat_accel: float, decel: float) -> np.ndarray:
    """(P,) [m/s] the highest speed at each point of a polyline (P, 2) from which a
    driver braking at ``decel`` [m/s^2] takes every bend ahead with a lateral
    acceleration ``v^2 * curvature`` of at most ``lat_accel`` [m/s^2]; inf where
    nothing ahead bends.

    Curvature is the heading change over ``CURVATURE_BASE_M`` of arc (robust to the
    polyline's sampling); the anticipation is the usual braking envelope
    ``v(s) = min over s' >= s of sqrt(v_bend(s')^2 + 2 decel (s' - s))``.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    step = np.hypot(*np.diff(pts, axis=0).T)
    s_all = np.concatenate([[0.0], np.cumsum(step)])
    keep = np.concatenate([[True], step > 1e-6])  # repeated points (a clipped route end) have no heading
    s, pts = s_all[keep], pts[keep]
    if len(pts) < 3:
        return np.full(len(s_all), np.inf)
    seg = np.diff(pts, axis=0)
    head = np.unwrap(np.arctan2(seg[:, 1], seg[:, 0]))  # (P-1,) of each segment, at its middle
    mid = 0.5 * (s[:-1] + s[1:])
    half = 0.5 * CURVATURE_BASE_M
    lo, hi = np.maximum(s - half, mid[0]), np.minimum(s + half, mid[-1])
    kappa = np.abs(np.interp(hi, mid, head) - np.interp(lo, mid, head)) / np.maximum(hi - lo, 1e-6)
    bend = np.sqrt(lat_accel / np.maximum(kappa, 1e-9))  # (P,) the speed each point allows itself
    ahead = s[None, :] - s[:, None]  # (P, P) [m] from point i to point j
    envelope = np.where(ahead >= 0.0, np.sqrt(bend[None, :] ** 2 + 2.0 * decel * np.maximum(ahead, 0.0)), np.inf)
    allowed = np.interp(s_all, s, np.minimum(envelope.min(axis=1), STRAIGHT_MPS))
    allowed[allowed >= STRAIGHT_MPS] = np.inf
    return allowed
