"""Routes through a road network and the navigation command derived from them.

A :class:`Route` is a sequence of highway-env lanes with their world-frame centreline
sampled as one polyline (lateral jumps between consecutive lanes, as at the end of an
on-ramp, are blended over the preceding lane so the line stays drivable). The
navigation command (left, straight, right) comes from the route's next junction
maneuver, never from a future trajectory: a junction maneuver is a run of consecutive
junction roads, and its command is the signed heading change from the road before it
to the road after it.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from highway_env.road.road import RoadNetwork

from coopdrive.geometry import (PolylineSegments, PolylineSet, curve_speeds, interp_polyline, points_in_convex,
                                polyline_arclength, polyline_segments, project_on_polyline, wrap_angle)
from coopdrive.sim.frames import hw_to_world_heading, hw_to_world_xy

LaneIndex = tuple[str, str, int]

SAMPLE_SPACING_M = 1.0  # [m] spacing of the centreline samples
BLEND_M = 30.0  # [m] longest stretch over which a lateral jump between lanes is blended
STRAIGHT_LIMIT_RAD = np.deg2rad(30.0)  # |heading change| below this is "straight"
UTURN_LIMIT_RAD = np.deg2rad(150.0)  # above this a turn is a U-turn, commanded as "left" (right-hand traffic)
NAV_HORIZON_M = 80.0  # [m] a maneuver is announced when its start is this close along the route
# How fast a driver takes the route's bends (traffic, and the expert's predictions of it):
# a comfortable lateral acceleration and the braking that gets down to it in time. 3 m/s^2
# takes highway-env's 9 m right turns at 5.2 m/s and its 13 m left turns at 6.2 m/s
# (highway-env drives them at the speed limit: 11 m/s^2 at 10 m/s).
TURN_LAT_ACCEL = 3.0  # [m/s^2]
TURN_DECEL = 2.0  # [m/s^2]
CURVE_GRID_M = 0.5  # [m] spacing of the tabulated curve speeds


class NavCommand(enum.IntEnum):
    """The planner's navigation command (``nav`` tensor values)."""

    LEFT = 0
    STRAIGHT = 1
    RIGHT = 2


@dataclass(frozen=True)
class Maneuver:
    """A junction maneuver along a route."""

    s_start: float  # [m] route arc length where the first junction road starts
    s_end: float  # [m] where the last one ends
    heading_change: float  # [rad] signed, counter-clockwise positive (world frame)
    command: NavCommand


def command_for(heading_change: float) -> NavCommand:
    """The command of a signed heading change [rad] (counter-clockwise = left)."""
    if abs(heading_change) >= UTURN_LIMIT_RAD or heading_change > STRAIGHT_LIMIT_RAD:
        return NavCommand.LEFT
    if heading_change < -STRAIGHT_LIMIT_RAD:
        return NavCommand.RIGHT
    return NavCommand.STRAIGHT


@dataclass(frozen=True)
class Route:
    """A route: lanes, world centreline and junction maneuvers."""

    lanes: tuple[LaneIndex, ...]  # highway-env lane indexes, lane ids resolved
    lane_start_s: np.ndarray  # (K,) [m] route arc length where each lane starts
    points: np.ndarray  # (P, 2) [m] world-frame centreline
    arclength: np.ndarray  # (P,) [m]
    maneuvers: tuple[Maneuver, ...]
    destination: str  # highway-env node the route ends at

    @property
    def length(self) -> float:
        return float(self.arclength[-1])

    @cached_property
    def roads(self) -> tuple[tuple[str, str], ...]:
        return tuple(lane[:2] for lane in self.lanes)

    def command_at(self, s: float, horizon_m: float = NAV_HORIZON_M) -> NavCommand:
        """The command at route arc length ``s`` [m]: the next unfinished maneuver if it
        starts within ``horizon_m``, else straight."""
        for m in self.maneuvers:
            if m.s_end > s:
                return m.command if m.s_start - s <= horizon_m else NavCommand.STRAIGHT
        return NavCommand.STRAIGHT

    def progress_on_lane(self, lane_index: LaneIndex, lane_s: float, hint: int = 0) -> tuple[float, int]:
        """Route arc length [m] of a vehicle at ``lane_s`` on ``lane_index``, and the index of
        that road in the route (``hint`` = where to start looking); (-1, -1) if off route."""
        roads = self.roads
        road = lane_index[:2]
        for k in range(max(hint, 0), len(roads)):
            if roads[k] == road:
                return self._lane_start_list[k] + lane_s, k
        return -1.0, -1

    @cached_property
    def segments(self) -> PolylineSegments:
        """The centreline's per-segment lengths and headings, computed once: every
        vehicle projects onto and reads poses from its route several times a frame."""
        return polyline_segments(self.points)

    @cached_property
    def _lane_start_list(self) -> list[float]:
        """``lane_start_s`` as Python floats: read per vehicle and frame, scalar indexing."""
        return self.lane_start_s.tolist()

    def project(self, xy: np.ndarray) -> tuple[float, float]:
        """Arc length [m] and signed lateral offset [m] (left positive) of a world point."""
        s, lateral = project_on_polyline(np.asarray(xy, dtype=np.float64), self.points, self.arclength, self.segments)
        return float(s), float(lateral)

    def pose_at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions (..., 2) [m] and headings (...) [rad] at arc lengths ``s``."""
        return interp_polyline(self.points, self.arclength, s, self.segments)

    @cached_property
    def curve_speed_table(self) -> list[float]:
        """[m/s] the bend speed limit (``TURN_LAT_ACCEL``, braking ``TURN_DECEL`` ahead of
        each bend; inf on straights) every ``CURVE_GRID_M`` from the route start: a list,
        read per vehicle and frame with scalar indexing."""
        pts, _ = self.pose_at(np.arange(0.0, self.length + CURVE_GRID_M, CURVE_GRID_M))
        return curve_speeds(pts, TURN_LAT_ACCEL, TURN_DECEL).tolist()

    @cached_property
    def curve_speed_array(self) -> np.ndarray:
        """``curve_speed_table`` as an array (batched lookups: :class:`RouteSet`)."""
        return np.asarray(self.curve_speed_table, dtype=np.float64)

    def curve_speed(self, s: float) -> float:
        """[m/s] the bend speed limit at route arc length ``s`` [m] (see ``curve_speed_table``)."""
        table = self.curve_speed_table
        return table[min(max(int(s / CURVE_GRID_M), 0), len(table) - 1)]

    def slowed_for_bends(self, s_now: float, s_free: np.ndarray, times: np.ndarray,
                         floor_mps: float = 0.0) -> np.ndarray:
        """(T,) [m] arc lengths at ``times`` [s] (increasing, after now) of a vehicle at
        ``s_now`` that would be at ``s_free`` on a straight road, slowed wherever that
        takes a bend faster than ``curve_speed`` (but never below ``floor_mps``).

        Python floats throughout (the same IEEE operations as numpy's), with
        :meth:`curve_speed`'s lookup written out: it runs once per step and vehicle."""
        table = self.curve_speed_table
        last = len(table) - 1
        out = []
        here, s_prev, t_prev = float(s_now), float(s_now), 0.0
        for sk, t in zip(np.asarray(s_free, dtype=np.float64).tolist(), times.tolist()):
            limit = table[min(max(int(here / CURVE_GRID_M), 0), last)]
            here += min(sk - s_prev, max(limit, floor_mps) * (t - t_prev))
            out.append(here)
            s_prev, t_prev = sk, t
        return np.array(out, dtype=np.float64)


class _RoutePack:
    """Every route posed through a :class:`RouteSet` so far, concatenated once: its
    polylines and curve-speed tables, and each route's index. A frame's vehicles drive
    the same few routes of a layout, so the pack is rebuilt only when a route is new to
    it; it holds the routes it packs (their ids stay unique) and starts afresh past
    ``MAX_ROUTES``."""

    MAX_ROUTES = 512

    def __init__(self):
        self.routes: list[Route] = []
        self.index: dict[int, int] = {}  # id(route) -> its row in the pack
        self._build()

    def add(self, routes) -> None:
        if len(self.routes) + len(routes) > self.MAX_ROUTES:
            self.routes, self.index = [], {}
        for r in routes:
            if id(r) not in self.index:
                self.index[id(r)] = len(self.routes)
                self.routes.append(r)
        self._build()

    def _build(self) -> None:
        self.polylines = PolylineSet([(r.points, r.arclength) for r in self.routes])
        tables = [r.curve_speed_array for r in self.routes]
        sizes = np.array([len(t) for t in tables], dtype=np.int64)
        self.table = np.concatenate(tables) if tables else np.zeros(0)  # every route's curve_speed_table
        self.table_start = np.cumsum(sizes) - sizes  # (Q,) where each one starts in `table`
        self.table_last = sizes - 1  # (Q,) its last entry
        # RouteSet._reach_table's cache, (floor [m/s], time step [s]) -> array [m]: a new
        # dict per build, so that a RouteSet keeps the one that matches its `table`
        self.reach: dict[tuple[float, float], np.ndarray] = {}


_PACK = _RoutePack()


class RouteSet:
    """The routes of many vehicles, one row each (vehicles may share a route): their poses
    and bend-slowed predictions in one numpy call per query instead of one per vehicle,
    equal bit for bit to :meth:`Route.pose_at` and :meth:`Route.slowed_for_bends`."""

    def __init__(self, routes):
        routes = list(routes)
        index = _PACK.index
        if any(id(r) not in index for r in routes):
            _PACK.add(routes)
            index = _PACK.index
        self.rows = np.array([index[id(r)] for r in routes], dtype=np.int64)  # (N,) each row's route in the pack
        self.polylines, self.table = _PACK.polylines, _PACK.table
        self.table_start = _PACK.table_start[self.rows]  # (N,) where each row's curve_speed_table starts
        self.table_last = _PACK.table_last[self.rows]  # (N,) its last entry
        self.reach = _PACK.reach

    def __len__(self) -> int:
        return len(self.rows)

    def subset(self, which: np.ndarray) -> "RouteSet":
        """The rows ``which`` (K,) of this set, as a set of their own (no route lookups)."""
        out = object.__new__(RouteSet)
        out.rows, out.polylines, out.table = self.rows[which], self.polylines, self.table
        out.table_start, out.table_last = self.table_start[which], self.table_last[which]
        out.reach = self.reach
        return out

    def pose_at(self, s: np.ndarray, which: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Positions (K, ..., 2) [m] and headings (K, ...) [rad] at arc lengths ``s`` (K, ...)
        [m] of rows ``which`` (K,) (default: all rows, K = N) along their routes."""
        rows = self.rows if which is None else self.rows[which]
        return self.polylines.pose_at(rows, s)

    def slowed_for_bends(self, s_now: np.ndarray, s_free: np.ndarray, times: np.ndarray,
                         floor_mps: float = 0.0) -> np.ndarray:
        """(N, T) :meth:`Route.slowed_for_bends` of every row: ``s_now`` (N,) [m], ``s_free``
        (N, T) [m] at ``times`` (T,) [s]. The same float operations, all rows at once.

        Each step depends on the one before, so this is a loop over the T steps, and a
        step's cost is its number of numpy calls (N is a few dozen at most). What does not
        depend on the step before is done before the loop: the straight-road advance of
        each step, and per time step the speed table floored and times the step's
        duration (``max(table, floor)[i] * dt`` is ``max(table[i], floor) * dt``: the same
        two roundings, done once per table instead of once per lookup)."""
        here = np.array(s_now, dtype=np.float64).reshape(-1)
        s_free = np.asarray(s_free, dtype=np.float64)
        n, steps = s_free.shape
        t_all = np.asarray(times, dtype=np.float64).tolist()
        dt = [t - t_prev for t, t_prev in zip(t_all, [0.0] + t_all[:-1])]  # Python floats: the same IEEE subtraction
        reach = [self._reach_table(float(floor_mps), d) for d in dt]  # [m] per table entry: the most a step may advance
        free = s_free.T  # (T, N)
        advance = np.empty((steps, n))  # [m] the straight-road advance over each step
        np.subtract(free[:1], here, out=advance[:1])
        np.subtract(free[1:], free[:-1], out=advance[1:])
        out = np.empty((steps, n))  # (T, N): each step writes its row, transposed once at the end
        q = np.empty(n)
        cell = np.empty(n, dtype=np.int64)
        start, last = self.table_start, self.table_last
        for k in range(steps):
            cell[...] = np.divide(here, _GRID, out=q)  # truncating cast, as astype(np.int64)
            np.add(start, np.minimum(np.maximum(cell, _ZERO, out=cell), last, out=cell), out=cell)
            step = reach[k].take(cell)
            here = np.add(here, np.minimum(advance[k], step, out=step), out=out[k])
        return np.ascontiguousarray(out.T)

    def _reach_table(self, floor_mps: float, dt: float) -> np.ndarray:
        """``max(table, floor_mps) * dt`` [m], cached per (floor, dt) in the pack build's dict."""
        key = (floor_mps, dt)
        table = self.reach.get(key)
        if table is None:
            if len(self.reach) >= 32:  # callers use one or two floors and a few time steps
                self.reach.clear()
            table = self.reach[key] = np.maximum(self.table, floor_mps) * dt
        return table


_GRID = np.array(CURVE_GRID_M)  # 0-d arrays: numpy converts a Python scalar operand on every call
_ZERO = np.zeros((), dtype=np.int64)


def resolve_lanes(network: RoadNetwork, start: LaneIndex, destination: str) -> tuple[LaneIndex, ...]:
    """The lanes of the shortest path from ``start`` to node ``destination`` (BFS, as
    highway-env's ``plan_route_to``), with lane ids chosen as highway-env's ``next_lane``
    does: the same id when the next road has as many lanes, else the closest lane."""
    path = network.shortest_path(start[1], destination) if start[1] != destination else [destination]
    if not path:
        raise ValueError(f"no route from lane {start} to node {destination!r}")
    lanes = [start]
    for a, b in zip(path[:-1], path[1:]):
        prev = lanes[-1]
        end = network.get_lane(prev).position(network.get_lane(prev).length, 0.0)
        next_id, _ = network.next_lane_given_next_road(prev[0], prev[1], prev[2], b, None, end)
        lanes.append((a, b, int(next_id)))
    return tuple(lanes)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def build_route(network: RoadNetwork, start: LaneIndex, destination: str,
                junction_roads: frozenset[tuple[str, str]] = frozenset()) -> Route:
    """A :class:`Route` from lane ``start`` to node ``destination``."""
    lanes = resolve_lanes(network, start, destination)
    pieces: list[np.ndarray] = []
    for k, index in enumerate(lanes):
        lane = network.get_lane(index)
        n = max(2, int(np.ceil(lane.length / SAMPLE_SPACING_M)) + 1)
        s = np.linspace(0.0, lane.length, n)
        pts = np.array([lane.position(si, 0.0) for si in s])  # highway-env frame
        if k + 1 < len(lanes):
            nxt = network.get_lane(lanes[k + 1])
            jump = np.hypot(*(nxt.position(0.0, 0.0) - lane.position(lane.length, 0.0)))
            if jump > 0.5:  # a lane change is built in: blend onto the next lane's extension
                window = min(BLEND_M, 0.8 * lane.length)
                w = _smoothstep((s - (lane.length - window)) / window)[:, None]
                ext = np.array([nxt.position(si - lane.length, 0.0) for si in s])
                pts = (1 - w) * pts + w * ext
        pieces.append(pts if k == 0 else pts[1:])
    starts = np.cumsum([0] + [len(p) for p in pieces[:-1]])
    points = hw_to_world_xy(np.vstack(pieces))
    keep = np.concatenate([[True], np.hypot(*np.diff(points, axis=0).T) > 1e-6])
    index_map = np.cumsum(keep) - 1
    points = points[keep]
    arclength = polyline_arclength(points)
    lane_start_s = arclength[index_map[np.maximum(starts - 1, 0)]]
    lane_start_s[0] = 0.0
    maneuvers = _maneuvers(network, lanes, lane_start_s, float(arclength[-1]), junction_roads)
    return Route(lanes, lane_start_s, points, arclength, maneuvers, destination)


def _maneuvers(network: RoadNetwork, lanes: tuple[LaneIndex, ...], lane_start_s: np.ndarray,
               length: float, junction_roads: frozenset[tuple[str, str]]) -> tuple[Maneuver, ...]:
    def heading(index: LaneIndex, at_end: bool) -> float:
        lane = network.get_lane(index)
        return float(hw_to_world_heading(lane.heading_at(lane.length if at_end else 0.0)))

    out, k = [], 0
    while k < len(lanes):
        if lanes[k][:2] not in junction_roads:
            k += 1
            continue
        j = k
        while j + 1 < len(lanes) and lanes[j + 1][:2] in junction_roads:
            j += 1
        h_in = heading(lanes[k - 1], True) if k > 0 else heading(lanes[k], False)
        h_out = heading(lanes[j + 1], False) if j + 1 < len(lanes) else heading(lanes[j], True)
        change = float(wrap_angle(h_out - h_in))
        s_end = float(lane_start_s[j + 1]) if j + 1 < len(lanes) else length
        out.append(Maneuver(float(lane_start_s[k]), s_end, change, command_for(change)))
        k = j + 1
    return tuple(out)


class RouteBook:
    """Routes of one layout, built once each, with the crosswalks each one crosses."""

    def __init__(self, layout):
        self.layout = layout
        self._routes: dict = {}
        self._crosswalks: dict = {}

    def route(self, entry_lane: LaneIndex, destination: str) -> Route:
        key = (entry_lane, destination)
        if key not in self._routes:
            r = build_route(self.layout.network, entry_lane, destination, self.layout.junction_roads)
            self._routes[key] = r
            rows = []
            for cw in self.layout.crosswalks:
                inside = np.flatnonzero(points_in_convex(r.points, cw.polygon))
                if len(inside):
                    rows.append((cw.id, r.arclength[inside[0]] - 0.5, r.arclength[inside[-1]] + 0.5))
            self._crosswalks[key] = np.array(rows, dtype=np.float64).reshape(-1, 3)
        return self._routes[key]

    def crosswalks(self, entry_lane: LaneIndex, destination: str) -> np.ndarray:
        """(K, 3) (crosswalk id, entry s [m], exit s [m]) along the route, in route order."""
        self.route(entry_lane, destination)
        return self._crosswalks[(entry_lane, destination)]
