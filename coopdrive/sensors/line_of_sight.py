"""Line of sight in 3D from a raised sensor, as vectorised segment tests in the plane.

Every obstacle is a set of vertical walls (the edges of an occluder polygon or of a
vehicle box) with a height. A sight line runs from the sensor at height ``H`` to a
point on the target at height ``h``; where its ground track crosses a wall at fraction
``t`` of the way, the line is at height ``H + t (h - H)`` and the wall blocks it if it is
taller than that. So a 6 m roadside lidar looks over a 2 m wall that a 1.5 m camera
cannot, and over a car but not a bus: the same rule covers both, with no special cases.

All sight lines of a sensor start at the same point, so the walls' terms relative to it
are computed once per wall (:class:`SightWalls`; once per scenario for static walls)
and only the ray-by-wall products are (R, E) arrays: :func:`blocked_sight_lines` is
:func:`coopdrive.geometry.segment_hits` plus the height test, fused, with the same
floating-point operations, so its answers are bit for bit those of the general test.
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

    ``terms`` is (7, E) float64, one contiguous row per quantity (so a scan joins static
    and vehicle walls with one concatenate): the wall's direction (x, y) = end - start,
    its start relative to the origin (x, y), their cross product, its height [m] and its
    owner's Snapshot row (-1 for static occluders; small integers, exact in float64).
    """

    terms: np.ndarray

    def __len__(self) -> int:
        return int(self.terms.shape[1])

    @staticmethod
    def seen_from(walls: Walls, origin: np.ndarray) -> "SightWalls":
        """The terms of ``walls`` for sight lines from ``origin`` (2,) [m]."""
        terms = np.empty((7, len(walls)))
        np.subtract(walls.end, walls.start, out=terms[0:2].T)
        np.subtract(walls.start, np.asarray(origin, dtype=np.float64), out=terms[2:4].T)
        return SightWalls._finish(terms, walls.height, walls.owner)

    @staticmethod
    def of_boxes(corners: np.ndarray, height: np.ndarray, owner: np.ndarray, origin: np.ndarray) -> "SightWalls":
        """The 4 side walls of each box, as :func:`vehicle_walls` builds them, seen from
        ``origin`` (2,) [m]: ``corners`` (V, 4, 2) [m], ``height`` (V,) [m], ``owner`` (V,) rows."""
        terms = np.empty((7, 4 * len(corners)))
        np.subtract(corners[:, _NEXT_CORNER], corners, out=terms[0:2].T.reshape(-1, 4, 2))
        np.subtract(corners, np.asarray(origin, dtype=np.float64), out=terms[2:4].T.reshape(-1, 4, 2))
        return SightWalls._finish(terms, np.repeat(height, 4), np.repeat(owner, 4))

    @staticmethod
    def _finish(terms: np.ndarray, height: np.ndarray, owner: np.ndarray) -> "SightWalls":
        """Fill in the cross product, heights and owners of ``terms`` with rows 0-3 set."""
        np.subtract(terms[2] * terms[1], terms[3] * terms[0], out=terms[4])  # start x direction
        terms[5], terms[6] = height, owner
        return SightWalls(terms)

    @staticmethod
    def concat(*parts: "SightWalls") -> "SightWalls":
        return SightWalls(np.concatenate([p.terms for p in parts], axis=1))


def blocked_sight_lines(origin: np.ndarray, origin_height: float, ends: np.ndarray, end_height: np.ndarray,
                        ray_owner: np.ndarray, walls: SightWalls) -> np.ndarray:
    """(R,) bool: is the sight line from ``origin`` (2,) at ``origin_height`` [m] to each of
    ``ends`` (R, 2) [m] at ``end_height`` (R,) [m] blocked by a wall it crosses short of
    its end below the wall's top? ``ray_owner`` (R,) is the Snapshot row (>= 0) of each
    ray's target: walls it owns never block it (static walls are owned by -1).

    The crossing is :func:`coopdrive.geometry.segment_hits`'s, term for term: with the
    wall direction e and start-from-origin q, the ray d crosses at t = (q x e) / (d x e)
    along itself and u = (q x d) / (d x e) along the wall, parallel when |d x e| <= EPS.
    """
    if len(walls) == 0 or len(ends) == 0:
        return np.zeros(len(ends), dtype=bool)
    ex, ey, qx, qy, q_cross_e, height, owner = walls.terms
    d = np.asarray(ends, dtype=np.float64) - np.asarray(origin, dtype=np.float64)  # (R, 2)
    dx, dy = d[:, :1], d[:, 1:]  # (R, 1)
    denom = dx * ey - dy * ex  # (R, E)
    # NaN where (nearly) parallel: every comparison below is then False, so a parallel
    # wall never blocks, as segment_hits' "no crossing" (inf) never does
    denom = np.where(np.abs(denom) > EPS, denom, np.nan)
    t = q_cross_e / denom
    u = (qx * dy - qy * dx) / denom
    rise = np.asarray(end_height, dtype=np.float64)[:, None] - origin_height  # (R, 1)
    blocked = (t >= 0.0) & (t < SHORT_OF_TARGET) & (u >= 0.0) & (u <= 1.0)
    blocked &= origin_height + t * rise < height  # the line passes below the wall's top
    blocked &= owner != np.asarray(ray_owner, dtype=np.float64)[:, None]
    return blocked.any(axis=1)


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
