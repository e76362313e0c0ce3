"""The drivable area as the planning metrics test it: lane surfaces, paved strips, static
obstacles, world frame.

Built from a road layout with the world's own surfaces (:func:`coopdrive.sim.lanemap.
ground_map`, the polygons the camera paints as road), so the metrics and the simulator
agree on where the road is. A point is on the drivable area when it lies inside some
lane surface or paved strip; the NAVSIM rules also ask which lanes a box touches ("in
several lanes") and whether it is in a junction.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from coopdrive.geometry import points_in_polygon

COLLINEAR_EPS = 1e-9  # [m^2] cross product under which a polygon vertex lies on its neighbours' line


def _simplify(polygon: np.ndarray) -> np.ndarray:
    """The same polygon without vertices on a straight edge (straight lanes are sampled
    every metre; the test then costs a few edges instead of hundreds)."""
    p = np.asarray(polygon, dtype=np.float64)
    for _ in range(len(p)):
        prev, nxt = np.roll(p, 1, axis=0), np.roll(p, -1, axis=0)
        a, b = p - prev, nxt - p
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        keep = (np.abs(cross) > COLLINEAR_EPS) | ((a * b).sum(-1) < 0)  # a fold back is a real vertex
        if keep.all() or keep.sum() < 3:
            return p
        p = p[keep]
    return p


def _in_polygons(points: np.ndarray, polygons: tuple[np.ndarray, ...], bounds: np.ndarray) -> np.ndarray:
    """(P, K) bool: point p inside polygon k; polygons whose bounding box misses a point skip it."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    out = np.zeros((len(pts), len(polygons)), bool)
    for k, poly in enumerate(polygons):
        x0, y0, x1, y1 = bounds[k]
        near = (pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1)
        if near.any():
            out[near, k] = points_in_polygon(pts[near], poly)
    return out


def _bounds(polygons: tuple[np.ndarray, ...]) -> np.ndarray:
    return np.array([[*p.min(axis=0), *p.max(axis=0)] for p in polygons]).reshape(-1, 4)


@dataclass(frozen=True)
class RoadArea:
    """``lanes``: each lane's surface (V, 2) [m]; ``junction`` (L,) bool: the lane lies in
    a junction; ``paved``: drivable surface outside lanes; ``static``: convex polygons of
    static obstacles (buildings, parked trucks) a box can hit."""

    lanes: tuple[np.ndarray, ...]
    junction: np.ndarray
    paved: tuple[np.ndarray, ...] = ()
    static: tuple[np.ndarray, ...] = ()
    _lane_bounds: np.ndarray = field(init=False, repr=False, compare=False)
    _paved_bounds: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lanes = tuple(_simplify(p) for p in self.lanes)
        paved = tuple(_simplify(p) for p in self.paved)
        object.__setattr__(self, "lanes", lanes)
        object.__setattr__(self, "paved", paved)
        object.__setattr__(self, "junction", np.asarray(self.junction, bool).reshape(len(lanes)))
        object.__setattr__(self, "static", tuple(np.asarray(p, np.float64) for p in self.static))
        object.__setattr__(self, "_lane_bounds", _bounds(lanes))
        object.__setattr__(self, "_paved_bounds", _bounds(paved))

    def lane_hits(self, points: np.ndarray) -> np.ndarray:
        """(..., L) bool: which lane surfaces each of the points (..., 2) lies in."""
        pts = np.asarray(points, dtype=np.float64)
        return _in_polygons(pts, self.lanes, self._lane_bounds).reshape(pts.shape[:-1] + (len(self.lanes),))

    def on_road(self, points: np.ndarray, lane_hits: np.ndarray | None = None) -> np.ndarray:
        """(...) bool: each of the points (..., 2) lies on the drivable area (a lane or a
        paved strip); ``lane_hits`` from :meth:`lane_hits` saves recomputing them."""
        pts = np.asarray(points, dtype=np.float64)
        hits = self.lane_hits(pts) if lane_hits is None else lane_hits
        on = hits.any(-1)
        if self.paved:
            on = on | _in_polygons(pts, self.paved, self._paved_bounds).any(-1).reshape(pts.shape[:-1])
        return on


def road_area_of(layout, static: tuple[np.ndarray, ...] = ()) -> RoadArea:
    """The :class:`RoadArea` of a :class:`~coopdrive.sim.roads.RoadLayout`: its lane
    surfaces (with their junction flags) and paved strips, as the world paints them, and
    the convex hull of each junction lane (the junction's tarmac)."""
    from coopdrive.sim.lanemap import ground_map

    ground = ground_map(layout)
    paved = tuple(ground.road_polygons[: len(layout.paved)])
    lanes = tuple(ground.road_polygons[len(layout.paved):])
    keys = [(a, b) for a, tos in layout.network.graph.items() for b, ls in tos.items() for _ in ls]
    if len(keys) != len(lanes):  # ground_map lists the lanes in the network's own order
        raise ValueError(f"layout {layout.name!r}: {len(lanes)} lane surfaces for {len(keys)} lanes")
    junction = np.array([k in layout.junction_roads for k in keys], bool)
    # highway-env draws a junction's turning lanes as bands; the tarmac between a band and
    # its chord is road too (a turning car's corners cut over it), so each junction lane's
    # convex hull is drivable
    hulls = tuple(_convex_hull(p) for p, j in zip(lanes, junction) if j)
    return RoadArea(lanes=lanes, junction=junction, paved=paved + hulls, static=static)


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """(V, 2) counter-clockwise convex hull of (P, 2) points."""
    from scipy.spatial import ConvexHull

    p = np.asarray(points, dtype=np.float64)
    return p[ConvexHull(p).vertices]
