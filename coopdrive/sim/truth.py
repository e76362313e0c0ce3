"""Ground truth of the world at one instant: the contract between the simulator and
every sensor, metric and expert.

Everything is in the project's world frame: x east, y north (metres), heading
counter-clockwise from +x (radians). Arrays are indexed by road user; egos are road
users too (``ego_rows`` says which rows). Sensors and metrics read a
:class:`Snapshot` and never touch highway-env objects, so they can be tested on
constructed scenes.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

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
