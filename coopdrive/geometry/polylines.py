"""Polylines: arc length, projection of points onto them, poses along them, bend speeds.

A polyline is (P, 2) points [m] with its cumulative arc length (P,) [m]. Routes, walkways
and the planner's path ahead are polylines; the projection (arc length and left-positive
lateral offset of the closest point) is written once, here, for all of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CURVATURE_BASE_M = 4.0  # [m] arc over which a polyline's heading change gives its curvature
STRAIGHT_MPS = 1e3  # [m/s] a bend allowing this or more is no bend (reported as inf)


def polyline_arclength(points: np.ndarray) -> np.ndarray:
    """(P, 2) polyline -> (P,) cumulative arc length [m] from the first point."""
    seg = np.hypot(*np.diff(points, axis=0).T)
    return np.concatenate([[0.0], np.cumsum(seg)])


@dataclass(frozen=True)
class PolylineSegments:
    """The per-segment quantities of a polyline that every projection and pose lookup
    needs; build once per polyline with :func:`polyline_segments` and pass them to
    :func:`project_on_polyline` and :func:`interp_polyline` (a route is read many times
    per frame, and these are most of a lookup's work). Arrays are (S,) or (S, 2), S = P - 1."""

    start: np.ndarray  # (S, 2) [m] first point of each segment
    delta: np.ndarray  # (S, 2) [m] end minus start
    length2: np.ndarray  # (S,) [m^2] squared length, at least 1e-12 (no zero divisors)
    length: np.ndarray  # (S,) [m] sqrt(length2)
    heading: np.ndarray  # (S,) [rad] direction of each segment
    # (2, S) [m] start and delta again, x and y rows contiguous: the one-point projection
    # works on whole rows (fewer, faster numpy calls than on strided columns)
    start_xy: np.ndarray
    delta_xy: np.ndarray


def polyline_segments(points: np.ndarray) -> PolylineSegments:
    """The :class:`PolylineSegments` of a (P, 2) polyline, P >= 2."""
    points = np.asarray(points, dtype=np.float64)
    start = points[:-1]
    delta = points[1:] - start
    length2 = np.maximum((delta ** 2).sum(-1), 1e-12)
    return PolylineSegments(start, delta, length2, np.sqrt(length2), np.arctan2(delta[:, 1], delta[:, 0]),
                            np.ascontiguousarray(start.T), np.ascontiguousarray(delta.T))


def _project_point(x: float, y: float, start_xy: np.ndarray, delta_xy: np.ndarray, length2: np.ndarray,
                   arclength: np.ndarray) -> tuple[float, float]:
    """:func:`project_on_polyline` of the one point (x, y) [m]: the same float operations
    on (S,) rows (``start_xy`` and ``delta_xy`` (2, S) [m], ``length2`` (S,) [m^2]), in
    place where a temporary is not read again, and the closest segment's arithmetic on
    Python floats (IEEE doubles, as numpy's scalars; sqrt is correctly rounded in both)."""
    ax, ay = start_xy
    dx, dy = delta_xy
    rel_x, rel_y = x - ax, y - ay
    u = rel_x * dx
    u += rel_y * dy  # the dot product, x term first
    u /= length2
    np.minimum(np.maximum(u, 0.0, out=u), 1.0, out=u)
    off_x = dx * u
    off_x += ax
    np.subtract(x, off_x, out=off_x)  # from the foot to the point
    off_y = dy * u
    off_y += ay
    np.subtract(y, off_y, out=off_y)
    d = np.hypot(off_x, off_y, out=off_x)
    j = int(d.argmin())
    u_j, d_j = float(u[j]), float(d[j])
    s = float(arclength[j]) + u_j * math.sqrt(float(length2[j]))
    cross = float(dx[j]) * float(rel_y[j]) - float(dy[j]) * float(rel_x[j])
    sign = 1.0 if cross > 0.0 else -1.0 if cross < 0.0 else 0.0 if cross == 0.0 else cross  # np.sign, NaN kept
    return s, sign * d_j


def project_on_polyline(xy: np.ndarray, points: np.ndarray, arclength: np.ndarray,
                        segments: PolylineSegments | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Arc length [m] of the closest point of the polyline to each of ``xy`` (..., 2),
    and the signed lateral offset [m] (positive to the left of the direction of travel);
    both of shape ``xy.shape[:-1]`` (0-d arrays for one point). ``segments``: the
    polyline's :func:`polyline_segments`, if the caller keeps them (same result, faster)."""
    xy = np.asarray(xy, dtype=np.float64)
    flat = xy.reshape(-1, 2)  # (K, 2)
    if len(flat) == 1:  # one point (a vehicle on its route, the ego on its plan): the common call
        x, y = flat[0].tolist()
        if segments is None:  # only what the projection reads, not all of polyline_segments
            rows = np.asarray(points, dtype=np.float64).T  # (2, P)
            start_xy = np.ascontiguousarray(rows[:, :-1])
            delta_xy = rows[:, 1:] - start_xy
            sq = delta_xy * delta_xy
            length2 = np.maximum(np.add(sq[0], sq[1], out=sq[0]), 1e-12)  # (delta ** 2).sum(-1)'s sum
        else:
            start_xy, delta_xy, length2 = segments.start_xy, segments.delta_xy, segments.length2
        s, lateral = _project_point(x, y, start_xy, delta_xy, length2, arclength)
        shape = xy.shape[:-1]
        return np.array(s).reshape(shape), np.array(lateral).reshape(shape)
    seg = polyline_segments(points) if segments is None else segments
    a, ab = seg.start, seg.delta  # (S, 2)
    rel = flat[:, None] - a  # (K, S, 2)
    # x and y terms added explicitly (what sum(-1) over 2 values does), and maximum/minimum
    # rather than clip: the same values, with less numpy call overhead
    dot = rel[..., 0] * ab[:, 0] + rel[..., 1] * ab[:, 1]
    u = np.minimum(np.maximum(dot / seg.length2, 0.0), 1.0)  # (K, S)
    off = flat[:, None] - (a + u[..., None] * ab)  # (K, S, 2) from the foot to the point
    d = np.hypot(off[..., 0], off[..., 1])  # (K, S)
    j = np.argmin(d, axis=1)
    rows = np.arange(len(flat))
    s = arclength[j] + u[rows, j] * seg.length[j]
    rel_j, ab_j = rel[rows, j], ab[j]  # (K, 2) the point from its segment's start; the segment
    cross = ab_j[:, 0] * rel_j[:, 1] - ab_j[:, 1] * rel_j[:, 0]
    lateral = np.sign(cross) * d[rows, j]
    return s.reshape(xy.shape[:-1]), lateral.reshape(xy.shape[:-1])


def interp_polyline(points: np.ndarray, arclength: np.ndarray, s: np.ndarray,
                    segments: PolylineSegments | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Positions (..., 2) [m] and headings (...) [rad] at arc lengths ``s``, clamped to
    the ends (a route's pose: nothing lies past its last point). ``segments``: the
    polyline's :func:`polyline_segments`, if the caller keeps them (same result, faster)."""
    s = np.asarray(s, dtype=np.float64)
    if segments is not None and s.ndim == 0 and s == s:  # one arc length, not NaN: a vehicle on its route
        return _interp_point(points, arclength, float(s), segments.heading)
    s = np.minimum(np.maximum(s, arclength[0]), arclength[-1])
    x = np.interp(s, arclength, points[:, 0])
    y = np.interp(s, arclength, points[:, 1])
    # s >= arclength[0], so the segment index is never negative; only s at the end needs the cap
    k = np.minimum(np.searchsorted(arclength, s, side="right") - 1, len(points) - 2)
    xy = np.empty(s.shape + (2,))
    xy[..., 0], xy[..., 1] = x, y
    if segments is not None:
        return xy, segments.heading[k]
    d = points[k + 1] - points[k]
    return xy, np.arctan2(d[..., 1], d[..., 0])


def _interp_point(points: np.ndarray, arclength: np.ndarray, s: float,
                  heading: np.ndarray) -> tuple[np.ndarray, np.floating]:
    """:func:`interp_polyline` at the one arc length ``s`` [m] (not NaN): np.interp's own
    formula (the sample itself on a sample, else ``slope * (s - x0) + y0``, from the
    other end where that is NaN) on Python floats, the same IEEE operations; ``heading``
    (S,) [rad] of each segment. Returns a (2,) position and a numpy float heading, as
    the batched path does for a 0-d ``s``."""
    last = len(arclength) - 1
    s = min(max(s, float(arclength[0])), float(arclength[last]))  # the sign of a zero s: it lies on a sample
    j = int(arclength.searchsorted(s, side="right")) - 1  # the last sample at or before s
    if j == last or float(arclength[j]) == s:
        xy = points[j].copy()
    else:
        x0, x1 = float(arclength[j]), float(arclength[j + 1])
        out = []
        for y0, y1 in zip(points[j].tolist(), points[j + 1].tolist()):
            slope = (y1 - y0) / (x1 - x0)
            y = slope * (s - x0) + y0
            if y != y:  # NaN (an infinite slope): from the segment's other end, else the repeated value
                y = slope * (s - x1) + y1
                if y != y and y0 == y1:
                    y = y0
            out.append(y)
        xy = np.array(out)
    return xy, heading[min(j, last - 1)]


class PolylineSet:
    """Many polylines, posed in one call: :func:`interp_polyline` of each, bit for bit.

    Built once from a sequence of (points (P, 2), arclength (P,)) pairs, each with at
    least 2 points and its arc length from its own first point; :meth:`pose_at` then
    takes per row the polyline to follow. The segment of each arc length is found once
    over all of them, on keys shifted by a multiple of a power of two per polyline (more
    than its length apart, so a search never leaves the row's polyline); rounding can
    merge a sample's key with a later arc length's, which exact comparisons on the
    polyline's own arc lengths undo. Values then follow ``np.interp``'s own formula.
    """

    def __init__(self, polylines):
        pts = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p, _ in polylines]
        arcs = [np.asarray(a, dtype=np.float64).reshape(-1) for _, a in polylines]
        sizes = np.array([len(a) for a in arcs], dtype=np.int64)
        self.starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)  # (Q + 1,)
        self.points = np.concatenate(pts) if pts else np.zeros((0, 2))  # (P, 2) [m]
        self.arclength = np.concatenate(arcs) if arcs else np.zeros(0)  # (P,) [m]
        longest = max((float(a[-1]) for a in arcs), default=0.0)
        self.span = 2.0 ** np.ceil(np.log2(max(longest, 1.0) + 1.0))  # [m] key shift per polyline
        self.keys = self.arclength + np.repeat(np.arange(len(arcs)) * self.span, sizes)  # (P,) increasing
        # (P, 2) np.interp's slope of the segment from each point to the next (unused at a
        # polyline's last point; non-finite after a repeated point, which is never interpolated)
        self.slope = np.zeros((len(self.arclength), 2))
        with np.errstate(divide="ignore", invalid="ignore"):
            self.slope[:-1] = (self.points[1:] - self.points[:-1]) / (self.arclength[1:] - self.arclength[:-1])[:, None]
        # no repeated point on any polyline (each one's last slope is never used): then no
        # pose can be NaN, and pose_at skips np.interp's fallback and its checks
        used = np.ones(len(self.arclength), dtype=bool)
        used[self.starts[1:] - 1] = False
        distinct = np.ones(len(self.arclength), dtype=bool)
        distinct[:-1] = (self.points[1:] != self.points[:-1]).any(axis=1)
        self.all_finite = bool((np.isfinite(self.slope).all(axis=1) & distinct)[used].all())
        # What pose_at gathers, one table per index kind, so that a lookup is one gather
        # (most calls pose a few rows: the number of numpy calls is the cost). Per point:
        # arc length, point, slope and the heading of the segment from it to the next
        # (np.arctan2 per element: the same value as from a gathered segment).
        heading = np.zeros(len(self.arclength))
        delta = self.points[1:] - self.points[:-1]
        heading[:-1] = np.arctan2(delta[:, 1], delta[:, 0])
        self._at_point = np.column_stack([self.arclength, self.points, self.slope, heading])  # (P, 6)
        # per polyline: arc length of its first and last point, key shift; its last point
        # and last segment (int64: indexes)
        last = self.starts[1:] - 1
        self._at_row = np.column_stack([self.arclength[self.starts[:-1]], self.arclength[last],
                                        np.arange(len(arcs)) * self.span]).reshape(-1, 3)  # (Q, 3)
        self._row_last = np.column_stack([last, last - 1]).reshape(-1, 2)  # (Q, 2)

    def __len__(self) -> int:
        return len(self.starts) - 1

    def pose_at(self, rows: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (N, ..., 2) [m] and headings (N, ...) [rad] at arc lengths ``s``
        (N, ...) [m] along polyline ``rows[n]`` (N,) of each row, clamped to its ends."""
        arc = self.arclength
        s = np.asarray(s, dtype=np.float64)
        rows = np.asarray(rows, dtype=np.int64)
        lead = (-1,) + (1,) * (s.ndim - 1)  # each row's polyline, broadcast over the trailing axes of s
        # ndarray.take rather than [] indexing: the same gather, a fraction of the call overhead
        at_row = self._at_row.take(rows, axis=0).reshape(lead + (3,))
        last = self._row_last.take(rows, axis=0).reshape(lead + (2,))
        hi = last[..., 0]  # index of each row's last point
        # maximum then minimum is np.clip's value but for the sign of a zero s, which only
        # matters on a sample, where the sample itself is returned
        s = np.minimum(np.maximum(s, at_row[..., 0]), at_row[..., 1])
        # shifting is monotone, so every sample at or before s is counted: j is never too
        # small; a later sample rounded onto the same key as s makes it too large
        j = np.searchsorted(self.keys, s + at_row[..., 2], side="right") - 1
        while True:  # exact: the last sample of the row's own polyline with arclength <= s
            arc_j = arc.take(j)
            down = arc_j > s  # never at the row's first point, where arclength <= s after the clip
            if not np.count_nonzero(down):
                break
            j = j - down
        k = np.minimum(j, last[..., 1])  # the segment a pose lies on (the last one at the end)
        seg = self._at_point.take(k, axis=0)  # (N, ..., 6)
        x0, p0, slope = seg[..., 0], seg[..., 1:3], seg[..., 3:5]
        if self.all_finite:
            xy = slope * (s - x0)[..., None] + p0
        else:
            x1, p1 = arc[k + 1], self.points[k + 1]
            with np.errstate(invalid="ignore"):  # inf * 0 after a repeated point: overwritten below
                xy = slope * (s - x0)[..., None] + p0
                bad = np.isnan(xy)
                if bad.any():  # np.interp's fallback for a non-finite slope: from the segment's other end
                    xy = np.where(bad, slope * (s - x1)[..., None] + p1, xy)
                    xy = np.where(np.isnan(xy) & (p0 == p1), p0, xy)
        on_sample = ((j == hi) | (arc_j == s))[..., None]  # np.interp returns the sample itself
        xy = np.where(on_sample, self.points.take(j, axis=0), xy)
        return xy, seg[..., 5].copy()


class Polyline:
    """A polyline extended straight past its last point: the planner's path ahead (the
    episode ends a little before the route does, and a plan may look past it).

    Unlike :func:`interp_polyline` a pose is the segment's start plus the distance along
    the segment's heading, so it extrapolates past both ends.
    """

    def __init__(self, points: np.ndarray):
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        keep = np.concatenate([[True], np.hypot(*np.diff(p, axis=0).T) > 1e-6])
        p = p[keep]
        if len(p) < 2:  # nothing left: straight ahead along +x
            p = np.array([p[0], p[0] + [1.0, 0.0]])
        self.points = p
        self.s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])  # (P,) [m]
        d = np.diff(p, axis=0)
        self.seg_heading = np.arctan2(d[:, 1], d[:, 0])  # (P-1,) [rad]

    def pose_at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (..., 2) [m] and headings (...) [rad] at arc lengths ``s`` [m]."""
        s = np.asarray(s, dtype=np.float64)
        k = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.seg_heading) - 1)
        h = self.seg_heading[k]
        along = s - self.s[k]
        xy = self.points[k] + along[..., None] * np.stack([np.cos(h), np.sin(h)], axis=-1)
        return xy, h

    def project(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arc length (K,) [m] and left-positive lateral offset (K,) [m] of points (K, 2)."""
        return project_on_polyline(np.asarray(xy, dtype=np.float64).reshape(-1, 2), self.points, self.s)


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
