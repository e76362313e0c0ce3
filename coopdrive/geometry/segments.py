"""Segments, rays and simple polygons: the building blocks of line of sight.

Rays (sensor -> target points) are tested against the edges of occluders and boxes,
all pairs at once; polygons are given by their vertices, world frame.
"""

from __future__ import annotations

import numpy as np

from coopdrive.geometry.frames import EPS, cross2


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


def _crossing(p0: np.ndarray, d: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where the lines p0 + t d and q0 + u (q1 - q0) cross, all pairs: ``p0`` and ``d``
    (R or 1, 1, 2), segments ``q0``, ``q1`` (E, 2) -> (R, E) t and u, both NaN where the
    lines are (nearly) parallel, so that every range test on them is False there."""
    q0 = np.asarray(q0, dtype=np.float64)[None]  # (1, E, 2)
    e = np.asarray(q1, dtype=np.float64)[None] - q0
    denom = cross2(d, e)  # (R, E)
    rel = q0 - p0
    denom = np.where(np.abs(denom) > EPS, denom, np.nan)
    return cross2(rel, e) / denom, cross2(rel, d) / denom


def segment_hits(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """(R, E) where segment p0_r -> p1_r crosses segment q0_e -> q1_e, as the fraction t
    in [0, 1] along the p segment; ``inf`` where they do not cross (or are parallel).

    The building block of line of sight: rays (sensor -> target points) against the
    edges of occluders and boxes.
    """
    p0 = np.asarray(p0, dtype=np.float64)[:, None]  # (R, 1, 2)
    t, u = _crossing(p0, np.asarray(p1, dtype=np.float64)[:, None] - p0, q0, q1)
    return np.where((t >= 0.0) & (t <= 1.0) & (u >= 0.0) & (u <= 1.0), t, np.inf)


def segments_intersect(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """(R, E) bool: does segment p0_r -> p1_r cross segment q0_e -> q1_e?"""
    return np.isfinite(segment_hits(p0, p1, q0, q1))


def ray_hits(origin: np.ndarray, direction: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """(R, E) parameter s >= 0 where the ray origin + s * direction_r crosses segment e;
    ``inf`` where it does not. ``origin`` (2,), ``direction`` (R, 2) (not normalised:
    s is in units of the direction's length)."""
    o = np.asarray(origin, dtype=np.float64).reshape(1, 1, 2)
    s, u = _crossing(o, np.asarray(direction, dtype=np.float64)[:, None], q0, q1)  # d: (R, 1, 2)
    return np.where((s >= 0.0) & (u >= 0.0) & (u <= 1.0), s, np.inf)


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

