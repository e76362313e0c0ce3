"""Line of sight in 3D from a raised sensor, as vectorised segment tests in the plane.

Every obstacle is a set of vertical walls (the edges of an occluder polygon or of a
vehicle box) with a height. A sight line runs from the sensor at height ``H`` to a
point on the target at height ``h``; where its ground track crosses a wall at fraction
``t`` of the way, the line is at height ``H + t (h - H)`` and the wall blocks it if it is
taller than that. So a 6 m roadside lidar looks over a 2 m wall that a 1.5 m camera
cannot, and over a car but not a bus: the same rule covers both, with no special cases.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopdrive.geometry import polygon_edges, segment_hits
from coopdrive.sim.truth import ObjectClass, Occluder, Snapshot

TARGET_POINT_HEIGHT_FRAC = 0.6  # sight lines aim at 60 % of a target's height [-]: the upper
# body of a car or person, where a lidar gets most returns and a camera sees the roofline
CORNER_SHRINK = 0.8  # corner sample points sit 80 % of the way from the centre to the corners [-],
# so a grazing sight line to a corner is not decided by the target's own edge
N_SAMPLE_POINTS = 5  # centre + 4 corners per target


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


def vehicle_walls(snapshot: Snapshot, min_height_m: float = 0.0) -> Walls:
    """The 4 side walls of every vehicle box at least ``min_height_m`` tall [m]."""
    rows = np.flatnonzero((snapshot.classes == ObjectClass.VEHICLE) & (snapshot.height >= min_height_m))
    c = snapshot.corners()[rows]  # (V, 4, 2)
    return Walls(c.reshape(-1, 2), np.roll(c, -1, axis=1).reshape(-1, 2),
                 np.repeat(snapshot.height[rows], 4), np.repeat(rows.astype(np.int64), 4))


def sample_points(snapshot: Snapshot) -> np.ndarray:
    """(N, 5, 2) points each sight line aims at: the box centre and 4 shrunk corners."""
    centre = snapshot.position[:, None, :]  # (N, 1, 2)
    corners = centre + CORNER_SHRINK * (snapshot.corners() - centre)  # (N, 4, 2)
    return np.concatenate([centre, corners], axis=1)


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
    ends = points.reshape(-1, 2)  # (R, 2), R = N * K
    starts = np.broadcast_to(np.asarray(origin, dtype=np.float64), ends.shape)
    t = segment_hits(starts, ends, walls.start, walls.end)  # (R, E), inf where no crossing
    ray_height = origin_height + t * (np.repeat(point_height, k)[:, None] - origin_height)
    own = walls.owner[None, :] == np.repeat(np.arange(n), k)[:, None]  # (R, E)
    blocked = (t < 1.0 - 1e-9) & (ray_height < walls.height[None, :]) & ~own
    return 1.0 - blocked.any(axis=1).reshape(n, k).mean(axis=1)
