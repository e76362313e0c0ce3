"""Ground truth of the world at one instant, and its painted ground: the contract
between the simulator and every sensor, metric and expert.

Everything is in the project's world frame: x east, y north (metres), heading
counter-clockwise from +x (radians). Arrays are indexed by road user; egos are road
users too (``ego_rows`` says which rows). Sensors and metrics read a
:class:`Snapshot` and never touch highway-env objects, so they can be tested on
constructed scenes. :class:`GroundMap` is the painted ground the camera renders.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from coopdrive.config import check
from coopdrive.geometry import box_corners


class ObjectClass(enum.IntEnum):
    """Road-user classes, the same set an SDSM can describe."""

    VEHICLE = 0  # cars, vans, trucks and buses (tell them apart by size)
    PEDESTRIAN = 1
    CYCLIST = 2
    ANIMAL = 3
    UNKNOWN = 4


@dataclass(frozen=True)
class Occluder:
    """A static obstacle that blocks sight lines and cannot be driven through."""

    polygon: np.ndarray  # (V, 2) float64 vertices, counter-clockwise, world frame [m]
    height: float  # [m] above ground
    kind: str  # "building", "parked_truck", "wall", ...


@dataclass(frozen=True)
class Snapshot:
    """State of every road user at ``time_s``; all arrays have length N (row = user)."""

    time_s: float  # [s] since the episode's reset
    ids: np.ndarray  # (N,) int64, stable for a road user within an episode
    classes: np.ndarray  # (N,) int8, values of ObjectClass
    position: np.ndarray  # (N, 2) float64, centre of the box, east/north [m]
    heading: np.ndarray  # (N,) float64 [rad], counter-clockwise from east
    velocity: np.ndarray  # (N, 2) float64, east/north [m/s]
    length: np.ndarray  # (N,) float64 [m], along the heading
    width: np.ndarray  # (N,) float64 [m]
    height: np.ndarray  # (N,) float64 [m]
    ego_rows: tuple[int, ...]  # rows of the ego vehicles, in ego order (ego_0 first)

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    @property
    def speed(self) -> np.ndarray:
        """(N,) float64 [m/s], magnitude of the velocity."""
        return np.hypot(self.velocity[:, 0], self.velocity[:, 1])

    def corners(self) -> np.ndarray:
        """(N, 4, 2) box corners, counter-clockwise: front-left, rear-left, rear-right, front-right."""
        return box_corners(self.position, self.heading, self.length, self.width)


def _as_polylines(items: tuple, name: str, min_points: int) -> None:
    for i, a in enumerate(items):
        arr = np.asarray(a)
        check(arr.ndim == 2 and arr.shape[1] == 2 and arr.shape[0] >= min_points
              and bool(np.isfinite(arr).all()), f"{name}[{i}]", getattr(arr, "shape", arr),
              f"a finite (P, 2) array with P >= {min_points}")


@dataclass(frozen=True)
class GroundMap:
    """Painted ground of a scenario, in the world frame; the simulator fills it from its lanes.

    Road polygons are drawn first, then crosswalks, then lane lines on top. A lane's
    surface is most simply its left boundary followed by its reversed right boundary.
    """

    road_polygons: tuple[np.ndarray, ...] = ()  # each (V, 2) [m]: drivable surface, V >= 3
    lane_lines: tuple[np.ndarray, ...] = ()  # each (P, 2) [m]: a painted line's centre polyline, P >= 2
    lane_line_dashed: tuple[bool, ...] = ()  # per lane line: dashed (True) or solid; () = all solid
    crosswalks: tuple[np.ndarray, ...] = ()  # each (V, 2) [m]; stripes run across its longest edge
    lane_line_width_m: float = 0.15  # painted line width [m]
    dash_length_m: float = 3.0  # painted part of a dashed line [m]
    dash_gap_m: float = 6.0  # gap between dashes [m]
    crosswalk_stripe_m: float = 0.5  # width of one zebra stripe and of one gap [m]

    def __post_init__(self) -> None:
        _as_polylines(self.road_polygons, "road_polygons", 3)
        _as_polylines(self.lane_lines, "lane_lines", 2)
        _as_polylines(self.crosswalks, "crosswalks", 3)
        check(len(self.lane_line_dashed) in (0, len(self.lane_lines)), "lane_line_dashed",
              len(self.lane_line_dashed), f"0 or {len(self.lane_lines)} flags (one per lane line)")
        for name in ("lane_line_width_m", "dash_length_m", "dash_gap_m", "crosswalk_stripe_m"):
            check(getattr(self, name) > 0, name, getattr(self, name), "> 0 [m]")

    def bounds(self) -> tuple[float, float, float, float] | None:
        """(x_min, y_min, x_max, y_max) of everything drawn [m], or None if the map is empty."""
        pts = [np.asarray(a, dtype=np.float64) for a in self.road_polygons + self.lane_lines + self.crosswalks]
        if not pts:
            return None
        allp = np.concatenate(pts)
        return (float(allp[:, 0].min()), float(allp[:, 1].min()),
                float(allp[:, 0].max()), float(allp[:, 1].max()))
