"""Lane geometry for MAP messages and the painted ground for the camera, both taken
from the layout's highway-env road network and converted to the world frame.

:class:`LaneMap` lists every lane as a J2735 MAP describes one: an id, a centreline
(nodes in the direction of travel), a width, the ingress/egress approach it belongs to,
and its connections with the maneuver each one makes. Crosswalks are lanes of their
own kind. :func:`ground_map` fills the world's :class:`~coopdrive.sim.truth.GroundMap`
(road surfaces, painted lines, crosswalks).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from highway_env.road.lane import LineType, StraightLane

from coopdrive.geometry import wrap_angle
from coopdrive.sim.frames import hw_to_world_heading, hw_to_world_xy
from coopdrive.sim.roads import CROSSWALK_WIDTH_M, RoadLayout
from coopdrive.sim.routes import NavCommand, command_for
from coopdrive.sim.truth import GroundMap

LaneIndex = tuple[str, str, int]

NODE_SPACING_M = 3.0  # [m] spacing of centreline nodes on curved lanes
MAX_NODES = 16  # J2735 allows 63 nodes; 16 keep a curved lane under ~2 cm error
SURFACE_SPACING_M = 1.0  # [m] sampling of lane surfaces and painted lines for the camera
MANEUVER_NAMES = {NavCommand.LEFT: "left", NavCommand.STRAIGHT: "straight", NavCommand.RIGHT: "right"}


@dataclass(frozen=True)
class MapLane:
    """One lane of the map, world frame."""

    lane_id: int  # 1..255, unique in the map
    key: tuple[str, str, int] | None  # highway-env lane index (None for crosswalks)
    kind: Literal["vehicle", "crosswalk"]
    centreline: np.ndarray  # (P, 2) [m], in the direction of travel (kerb to kerb for crosswalks)
    width_m: float  # [m]
    ingress_approach: int  # MAP approach id traffic enters by (0 = none)
    egress_approach: int  # MAP approach id traffic leaves by (0 = none)
    connects_to: tuple[tuple[int, str], ...]  # (lane id, maneuver: "left", "straight" or "right")
    speed_limit_mps: float  # [m/s]


@dataclass(frozen=True)
class LaneMap:
    """All lanes of a layout; the reference point is the world origin."""

    lanes: tuple[MapLane, ...]

    def __len__(self) -> int:
        return len(self.lanes)

    def by_key(self, key: LaneIndex) -> MapLane:
        for lane in self.lanes:
            if lane.key == key:
                return lane
        raise KeyError(key)

    def vehicle_lanes(self) -> tuple[MapLane, ...]:
        return tuple(lane for lane in self.lanes if lane.kind == "vehicle")


def _sample(lane, lateral: float, spacing: float, max_nodes: int | None = None) -> np.ndarray:
    if isinstance(lane, StraightLane) and type(lane) is StraightLane:
        s = np.array([0.0, lane.length])
    else:
        n = int(np.ceil(lane.length / spacing)) + 1
        n = max(3, n if max_nodes is None else min(n, max_nodes))
        s = np.linspace(0.0, lane.length, n)
    return hw_to_world_xy(np.array([lane.position(si, lateral) for si in s]))


def lane_map(layout: RoadLayout) -> LaneMap:
    """The :class:`LaneMap` of a layout."""
    net = layout.network
    keys = [(a, b, i) for a, tos in net.graph.items() for b, lanes in tos.items() for i in range(len(lanes))]
    ids = {k: n + 1 for n, k in enumerate(keys)}

    def heading(k: LaneIndex, at_end: bool) -> float:
        lane = net.get_lane(k)
        return float(hw_to_world_heading(lane.heading_at(lane.length if at_end else 0.0)))

    def successors(k: LaneIndex) -> list[LaneIndex]:
        _from, _to, _id = k
        out = []
        end = net.get_lane(k).position(net.get_lane(k).length, 0.0)
        for nxt in net.graph.get(_to, {}):
            nid, _ = net.next_lane_given_next_road(_from, _to, _id, nxt, None, end)
            out.append((_to, nxt, int(nid)))
        return out

    def exits_through_junction(k: LaneIndex, depth: int = 0) -> list[LaneIndex]:
        """Non-junction lanes reached from ``k`` through junction roads only."""
        out = []
        for nxt in successors(k):
            if nxt[:2] in layout.junction_roads and depth < 12:
                out += exits_through_junction(nxt, depth + 1)
            elif nxt[:2] not in layout.junction_roads:
                out.append(nxt)
        return out

    lanes = []
    for k in keys:
        lane = net.get_lane(k)
        ingress, egress = layout.approaches.get(k[:2], (0, 0))
        if k[:2] in layout.junction_roads:
            conns = [(ids[n], "straight") for n in successors(k)]
        else:
            conns = []
            for n in successors(k):
                if n[:2] in layout.junction_roads:
                    for e in exits_through_junction(n):
                        change = float(wrap_angle(heading(e, False) - heading(k, True)))
                        conns.append((ids[e], MANEUVER_NAMES[command_for(change)]))
                else:
                    conns.append((ids[n], "straight"))
        lanes.append(MapLane(
            lane_id=ids[k], key=k, kind="vehicle",
            centreline=_sample(lane, 0.0, NODE_SPACING_M, MAX_NODES), width_m=float(lane.width_at(0.0)),
            ingress_approach=ingress, egress_approach=egress, connects_to=tuple(dict.fromkeys(conns)),
            speed_limit_mps=float(lane.speed_limit),
        ))
    for cw in layout.crosswalks:
        lanes.append(MapLane(
            lane_id=len(lanes) + 1, key=None, kind="crosswalk", centreline=cw.kerbs.copy(),
            width_m=CROSSWALK_WIDTH_M, ingress_approach=cw.approach, egress_approach=cw.approach,
            connects_to=(), speed_limit_mps=0.0,
        ))
    return LaneMap(tuple(lanes))


def ground_map(layout: RoadLayout) -> GroundMap:
    """Road surfaces, painted lane lines and crosswalks of a layout, for the camera."""
    polys, lines, dashed = list(layout.paved), [], []
    for lane in layout.network.lanes_list():
        w = float(lane.width_at(0.0))
        left = _sample(lane, -w / 2, SURFACE_SPACING_M)  # highway-env's negative lateral is the world left
        right = _sample(lane, w / 2, SURFACE_SPACING_M)
        polys.append(np.vstack([left, right[::-1]]))
        for side, line_type in zip((-1.0, 1.0), lane.line_types or ()):
            if line_type in (LineType.STRIPED, LineType.CONTINUOUS, LineType.CONTINUOUS_LINE):
                lines.append(_sample(lane, side * w / 2, SURFACE_SPACING_M))
                dashed.append(line_type == LineType.STRIPED)
    return GroundMap(
        road_polygons=tuple(polys), lane_lines=tuple(lines), lane_line_dashed=tuple(dashed),
        crosswalks=tuple(cw.polygon for cw in layout.crosswalks),
    )
