"""Line of sight in 3D from a raised sensor, as vectorised segment tests in the plane.

Every obstacle is a set of vertical walls (the edges of an occluder polygon or of a
vehicle box) with a height. A sight line runs from the sensor at height ``H`` to a
point on the target at height ``h``; where its ground track crosses a wall at fraction
``t`` of the way, the line is at height ``H + t (h - H)`` and the wall blocks it if it is
taller than that. So a 6 m roadside lidar looks over a 2 m wall that a 1.5 m camera
cannot, and over a car but not a bus: the same rule covers both, with no special cases.

All sight lines of a sensor start at the same point, so the walls' terms relative to it
are computed once per wall (:class:`SightWalls`; once per scenario for static walls).
:func:`blocked_sight_lines` is :func:`coopdrive.geometry.segment_hits` plus the height
test, fused, with the same floating-point operations, so its answers are bit for bit
those of the general test. It runs that test only on the (ray, wall) pairs that can
cross: a wall seen from the origin fills a sector of bearings, and a ray whose bearing
lies outside it (by more than a margin far above rounding) cannot reach the wall. The
rays are sorted by bearing once per scan, so each wall's candidates are one run of
them, found by binary search, and the (R, E) arrays are never formed (at a crossing
with 24 road users about 4 % of the pairs remain). A skipped pair is one the full test
could not have called blocked, so the answers are those of testing every pair.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopdrive.geometry import EPS, polygon_edges
from coopdrive.sim.truth import ObjectClass, Occluder, Snapshot

TARGET_POINT_HEIGHT_FRAC = 0.6  # sight lines aim at 60 % of a target's height [-]: the upper
# body of a car or person, where a lidar gets most returns and a camera sees the roofline
CORNER_SHRINK = 0.8  # corner sample points sit 80 % of the way from the centre to the corners [-],
# so a grazing sight line to a corner is not decided by the target's own edge
N_SAMPLE_POINTS = 5  # centre + 4 corners per target
SHORT_OF_TARGET = 1.0 - 1e-9  # a wall crossed at t >= this [-] is the target's own surface, not in front of it
# The sector prefilter's margins. For a wall whose line passes the origin at a distance of
# at least NEAR_LINE_FRAC times its farther end's, rounding can put a crossing found by
# the full test at most ~1e-9 rad outside the wall's exact sector (the error grows as
# that ratio shrinks), so sectors are widened by SECTOR_MARGIN_RAD. Walls whose line
# passes nearer (the origin on or beside the wall's line, walls of length 0) are tested
# against every ray. (A test of the wall's distance against the ray's length would skip
# only ~5 % more pairs and cost more numpy calls than the pairs it skips.)
SECTOR_MARGIN_RAD = 1e-7
NEAR_LINE_FRAC = 1e-6


@dataclass(frozen=True)
class Walls:
    """Vertical wall segments that block sight lines."""

    start: np.ndarray  # (E, 2) float64 [m], world frame
    end: np.ndarray  # (E, 2) float64 [m]
    height: np.ndarray  # (E,) float64 [m] above ground
    owner: np.ndarray  # (E,) int64: Snapshot row of the vehicle, or -1 for static occluders

    def __len__(self) -> int:
        return int(self.height.shape[0])

    @staticmethod
    def concat(*parts: "Walls") -> "Walls":
        return Walls(np.concatenate([p.start for p in parts]).reshape(-1, 2),
                     np.concatenate([p.end for p in parts]).reshape(-1, 2),
                     np.concatenate([p.height for p in parts]),
                     np.concatenate([p.owner for p in parts]))


def occluder_walls(occluders: tuple[Occluder, ...] | list[Occluder]) -> Walls:
    """The walls of static occluders (computed once per scenario)."""
    start, end, owner = polygon_edges([o.polygon for o in occluders])
    heights = np.array([o.height for o in occluders], dtype=np.float64)
    return Walls(start, end, heights[owner] if len(owner) else np.zeros(0),
                 np.full(len(owner), -1, dtype=np.int64))


def vehicle_walls(snapshot: Snapshot, min_height_m: float = 0.0, corners: np.ndarray | None = None) -> Walls:
    """The 4 side walls of every vehicle box at least ``min_height_m`` tall [m].
    ``corners``: the snapshot's (N, 4, 2) box corners, if the caller has them already."""
    rows = np.flatnonzero((snapshot.classes == ObjectClass.VEHICLE) & (snapshot.height >= min_height_m))
    c = (snapshot.corners() if corners is None else corners)[rows]  # (V, 4, 2)
    return Walls(c.reshape(-1, 2), c[:, _NEXT_CORNER].reshape(-1, 2),
                 np.repeat(snapshot.height[rows], 4), np.repeat(rows.astype(np.int64), 4))


_NEXT_CORNER = np.array([1, 2, 3, 0])  # a box's edges run from each corner to the next, closing the loop


def sample_points(snapshot: Snapshot, corners: np.ndarray | None = None) -> np.ndarray:
    """(N, 5, 2) points each sight line aims at: the box centre and 4 shrunk corners.
    ``corners``: the snapshot's (N, 4, 2) box corners, if the caller has them already."""
    centre = snapshot.position[:, None, :]  # (N, 1, 2)
    corners = snapshot.corners() if corners is None else corners
    out = np.empty((len(snapshot), N_SAMPLE_POINTS, 2))
    out[:, :1] = centre
    out[:, 1:] = centre + CORNER_SHRINK * (corners - centre)  # (N, 4, 2)
    return out


@dataclass(frozen=True)
class SightWalls:
    """Walls as seen from one sensor origin: the per-wall terms of every sight-line test.

    ``terms`` is (9, E) float64, one contiguous row per quantity (so a scan joins static
    and vehicle walls with one concatenate): the wall's direction (x, y) = end - start,
    its start relative to the origin (x, y), their cross product, its height [m] and its
    owner's Snapshot row (-1 for static occluders; small integers, exact in float64);
    then the sector [low, high] [rad] of bearings from the origin through which a ray can
    reach the wall, margin included (low in (-2 pi - margin, pi], high - low < 2 pi;
    [-pi, pi] for a wall tested against every ray).
    """

    terms: np.ndarray

    def __len__(self) -> int:
        return int(self.terms.shape[1])

    @staticmethod
    def seen_from(walls: Walls, origin: np.ndarray) -> "SightWalls":
        """The terms of ``walls`` for sight lines from ``origin`` (2,) [m]."""
        terms = np.empty((_N_TERMS, len(walls)))
        np.subtract(walls.end, walls.start, out=terms[0:2].T)
        np.subtract(walls.start, np.asarray(origin, dtype=np.float64), out=terms[2:4].T)
        end = walls.end - np.asarray(origin, dtype=np.float64)  # (E, 2)
        return SightWalls._finish(terms, walls.height, walls.owner, np.arctan2(end[:, 1], end[:, 0]),
                                  np.hypot(end[:, 0], end[:, 1]))

    @staticmethod
    def of_boxes(corners: np.ndarray, height: np.ndarray, owner: np.ndarray, origin: np.ndarray) -> "SightWalls":
        """The 4 side walls of each box, as :func:`vehicle_walls` builds them, seen from
        ``origin`` (2,) [m]: ``corners`` (V, 4, 2) [m], ``height`` (V,) [m], ``owner`` (V,) rows."""
        terms = np.empty((_N_TERMS, 4 * len(corners)))
        np.subtract(corners.take(_NEXT_CORNER, axis=1), corners, out=terms[0:2].T.reshape(-1, 4, 2))
        np.subtract(corners, np.asarray(origin, dtype=np.float64), out=terms[2:4].T.reshape(-1, 4, 2))
        # each wall ends at the next wall's start: its end's bearing and distance are those
        # of the next corner (terms 7 and 8 hold the corners' until _finish overwrites them)
        np.arctan2(terms[3], terms[2], out=terms[7])
        np.hypot(terms[2], terms[3], out=terms[8])
        ends = terms[7:9].reshape(2, -1, 4).take(_NEXT_CORNER, axis=2).reshape(2, -1)
        return SightWalls._finish(terms, np.repeat(height, 4), np.repeat(owner, 4), ends[0], ends[1],
                                  terms[7], terms[8])

    @staticmethod
    def _finish(terms: np.ndarray, height: np.ndarray, owner: np.ndarray, end_bearing: np.ndarray,
                end_distance: np.ndarray, start_bearing: np.ndarray | None = None,
                start_distance: np.ndarray | None = None) -> "SightWalls":
        """Fill in the cross product, heights, owners and sectors of ``terms`` with rows 0-3
        set, given the bearings [rad] and distances [m] of the walls' ends from the origin
        (and of their starts, if known: they may be rows 7 and 8 of ``terms``)."""
        ex, ey, qx, qy = terms[0:4]
        np.subtract(qx * ey, qy * ex, out=terms[4])  # start x direction
        terms[5], terms[6] = height, owner
        if start_bearing is None:
            start_bearing, start_distance = np.arctan2(qy, qx), np.hypot(qx, qy)
        # the wall's line passes |start x direction| / |direction| from the origin: walls whose
        # line passes (nearly) through it, or of length 0, are tested against every ray
        near_line = np.abs(terms[4]) <= NEAR_LINE_FRAC * np.hypot(ex, ey) * np.maximum(start_distance, end_distance)
        span = end_bearing - start_bearing  # the signed turn from the start's bearing to the end's,
        span += np.pi  # wrapped to [-pi, pi) (the sector between them is the one < pi wide)
        span %= 2.0 * np.pi
        span -= np.pi
        low = np.minimum(span, 0.0)
        low += start_bearing
        np.abs(span, out=span)
        span += low  # the sector's high end
        np.subtract(low, SECTOR_MARGIN_RAD, out=terms[7])
        np.add(span, SECTOR_MARGIN_RAD, out=terms[8])
        if near_line.any():
            terms[7:9, near_line] = np.array([[-np.pi], [np.pi]])
        return SightWalls(terms)

    @staticmethod
    def concat(*parts: "SightWalls") -> "SightWalls":
        return SightWalls(np.concatenate([p.terms for p in parts], axis=1))


_N_TERMS = 9  # rows of SightWalls.terms


def _candidate_pairs(d: np.ndarray, walls: SightWalls) -> tuple[np.ndarray, np.ndarray]:
    """(ray, wall) index pairs (K,), (K,) that may cross: the ray's bearing within the
    wall's sector. ``d`` (R, 2) the rays [m]. A superset of the crossing pairs (see
    SightWalls' sectors and the margins)."""
    r = len(d)
    bearing = np.arctan2(d[:, 1], d[:, 0])  # (R,): rays of length 0 get 0 and never block
    np.fmin(bearing, np.pi, out=bearing)  # NaN (a ray that never blocks) to pi: the bearings sort
    order = np.argsort(bearing)
    ray_bearing = bearing.take(order)
    # the sorted bearings one turn down, as they are and one turn up: each sector (< 2 pi
    # wide, within (-2 pi - margin, 2 pi + margin)) is one run of it, with no ray twice
    turns = np.concatenate((ray_bearing - 2.0 * np.pi, ray_bearing, ray_bearing + 2.0 * np.pi))
    first = turns.searchsorted(walls.terms[7], side="left")
    count = turns.searchsorted(walls.terms[8], side="right") - first
    total = int(count.sum())
    wall = np.repeat(np.arange(len(walls)), count)
    # within wall j's run, its k-th pair takes the run's k-th entry
    start = np.cumsum(count)
    start -= count
    place = np.arange(total) + np.repeat(first - start, count)
    place %= r
    return order.take(place), wall


def blocked_sight_lines(origin: np.ndarray, origin_height: float, ends: np.ndarray, end_height: np.ndarray,
                        ray_owner: np.ndarray, walls: SightWalls) -> np.ndarray:
    """(R,) bool: is the sight line from ``origin`` (2,) at ``origin_height`` [m] to each of
    ``ends`` (R, 2) [m] at ``end_height`` (R,) [m] blocked by a wall it crosses short of
    its end below the wall's top? ``ray_owner`` (R,) is the Snapshot row (>= 0) of each
    ray's target: walls it owns never block it (static walls are owned by -1).

    The crossing is :func:`coopdrive.geometry.segment_hits`'s, term for term: with the
    wall direction e and start-from-origin q, the ray d crosses at t = (q x e) / (d x e)
    along itself and u = (q x d) / (d x e) along the wall, parallel when |d x e| <= EPS.
    Each pair's test is the same elementwise operations whether it runs in an (R, E)
    array or in the list of candidate pairs, so the answers are the same bit for bit.
    """
    if len(walls) == 0 or len(ends) == 0:
        return np.zeros(len(ends), dtype=bool)
    d = np.asarray(ends, dtype=np.float64) - np.asarray(origin, dtype=np.float64)  # (R, 2)
    ray, wall = _candidate_pairs(d, walls)
    # (take: numpy's fast path for gathers along one axis, a few times faster than [])
    ex, ey, qx, qy, q_cross_e, height, owner = walls.terms[:7].take(wall, axis=1)  # (7, K)
    dx, dy = d.take(ray, axis=0).T  # (K,)
    denom = dx * ey - dy * ex
    # NaN where (nearly) parallel: every comparison below is then False, so a parallel
    # wall never blocks, as segment_hits' "no crossing" (inf) never does
    denom = np.where(np.abs(denom) > EPS, denom, np.nan)
    t = q_cross_e / denom
    u = (qx * dy - qy * dx) / denom
    rise = np.asarray(end_height, dtype=np.float64).take(ray) - origin_height
    hit = (t >= 0.0) & (t < SHORT_OF_TARGET) & (u >= 0.0) & (u <= 1.0)
    hit &= origin_height + t * rise < height  # the line passes below the wall's top
    hit &= owner != np.asarray(ray_owner, dtype=np.float64).take(ray)
    blocked = np.zeros(len(d), dtype=bool)
    blocked[ray.compress(hit)] = True
    return blocked


def visible_fraction(origin: np.ndarray, origin_height: float, points: np.ndarray,
                     point_height: np.ndarray, walls: Walls) -> np.ndarray:
    """(N,) fraction of each target's K sample points that the sensor can see.

    ``origin`` (2,) sensor position [m]; ``points`` (N, K, 2) [m]; ``point_height`` (N,)
    [m]. A target's own walls (owner == its row) never block its sight lines.
    """
    n, k = points.shape[:2]
    if n == 0:
        return np.zeros(0)
    if len(walls) == 0:
        return np.ones(n)
    blocked = blocked_sight_lines(origin, origin_height, points.reshape(-1, 2), np.repeat(point_height, k),
                                  np.repeat(np.arange(n), k), SightWalls.seen_from(walls, origin))
    return 1.0 - blocked.reshape(n, k).sum(axis=1) / k
