"""Road networks: highway-env's lane graphs plus what the project adds around them.

Each builder returns a :class:`RoadLayout`: highway-env's ``RoadNetwork`` (in
highway-env's own y-down frame, as its vehicles need it) and, in the world frame,
everything highway-env does not model: named entries and exits, which roads form a
junction (for navigation commands), MAP approach ids, crosswalks, sidewalks and the
walking paths of pedestrians and cyclists. Builders register by name
(``WorldConfig.network``); highway-env's own ``_make_road`` methods are reused where
they exist, so the intersection is exactly highway-env's intersection-v0.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Callable

import numpy as np
from highway_env.envs.intersection_env import IntersectionEnv
from highway_env.envs.merge_env import MergeEnv
from highway_env.envs.roundabout_env import RoundaboutEnv
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import RoadNetwork

from coopdrive.sim.config import WorldConfig
from coopdrive.sim.frames import world_to_hw_xy
from coopdrive.sim.walkways import WalkPath, arc_points, intersection_walks, midblock_walks

LaneIndex = tuple[str, str, int]

LANE_WIDTH_M = 4.0  # [m] highway-env's default lane width, used by every network here


@dataclass(frozen=True)
class Crosswalk:
    """A marked pedestrian crossing, world frame."""

    id: int
    polygon: np.ndarray  # (4, 2) [m] counter-clockwise
    kerbs: np.ndarray  # (2, 2) [m] the waiting points on its two sides
    approach: int  # MAP approach id of the road it crosses (0 = none)


@dataclass
class RoadLayout:
    """A road network and its world-frame surroundings."""

    name: str
    network: RoadNetwork  # highway-env frame (y down)
    entries: dict[str, LaneIndex]  # entry name -> first lane of an ego or a vehicle
    exits: dict[str, dict[str, str]]  # entry name -> maneuver -> destination node
    traffic_entries: tuple[str, ...]  # entries used by background traffic
    junction_roads: frozenset[tuple[str, str]]  # (from, to) roads inside junctions
    approaches: dict[tuple[str, str], tuple[int, int]]  # road -> (ingress, egress) MAP approach ids
    crosswalks: list[Crosswalk] = field(default_factory=list)
    sidewalks: list[np.ndarray] = field(default_factory=list)  # (V, 2) [m] polygons
    paved: list[np.ndarray] = field(default_factory=list)  # (V, 2) [m] road surface outside lanes (parking strips)
    walk_paths: list[WalkPath] = field(default_factory=list)  # VRU path templates
    right_of_way: bool = True  # whether crossing conflicts exist (priority regulation needed)

    def lane(self, index: LaneIndex):
        return self.network.get_lane(index)


_BUILDERS: dict[str, Callable[[WorldConfig], RoadLayout]] = {}


def register_network(name: str):
    """Decorator: register a layout builder under ``WorldConfig.network`` = ``name``."""

    def deco(fn: Callable[[WorldConfig], RoadLayout]) -> Callable[[WorldConfig], RoadLayout]:
        _BUILDERS[name] = fn
        return fn

    return deco


def build_layout(config: WorldConfig) -> RoadLayout:
    """The layout of ``config.network`` with every lane's speed limit set from the config.

    Each call builds fresh lane objects, so worlds never share mutable road state.
    """
    layout = _BUILDERS[config.network](config)
    for lanes in (ln for tos in layout.network.graph.values() for ln in tos.values()):
        for lane in lanes:
            lane.speed_limit = config.speed_limit_mps
    return layout


def _highway_env_network(env_cls) -> RoadNetwork:
    """Run a highway-env env's ``_make_road`` on a stand-in and keep only its network.

    ``_make_road`` reads nothing but two display flags and the env's random generator
    (unused by the geometry), so the stand-in gets exactly the shipped road geometry
    without creating an env (and without its class-level side effects).
    """
    shim = SimpleNamespace(
        config={"show_trajectories": False, "neighbour_vehicles_connected_lanes": False},
        np_random=np.random.default_rng(0),
    )
    env_cls._make_road(shim)
    return shim.road.network


# --------------------------------------------------------------------------- intersection
ARM_NAMES = ("south", "west", "north", "east")  # highway-env's corner index k = 0..3
ARM_OUT = np.array([[0.0, -1.0], [-1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])  # world outward unit vector of arm k
CROSSWALK_DISTANCE_M = 13.5  # [m] centre of each crosswalk from the intersection centre
CROSSWALK_WIDTH_M = 3.0  # [m] along the road
SIDEWALK_BAND_M = (4.5, 8.0)  # [m] lateral extent of the sidewalks from the road centreline
WALK_OFFSET_M = 5.5  # [m] lateral offset of walking paths and kerb waiting points
INTERSECTION_OUTER_M = 11.0  # [m] where highway-env's arms meet the junction (turn radius 9 + 2)
INTERSECTION_ARM_END_M = 111.0  # [m] far end of each arm


def _left(u: np.ndarray) -> np.ndarray:
    return np.array([-u[1], u[0]])


@register_network("intersection")
def intersection(config: WorldConfig) -> RoadLayout:
    """highway-env's 4-way intersection (intersection-v0) with crosswalks and sidewalks."""
    net = _highway_env_network(IntersectionEnv)
    entries = {ARM_NAMES[k]: (f"o{k}", f"ir{k}", 0) for k in range(4)}
    # highway-env: right turn ir{k} -> il{k-1}, left ir{k} -> il{k+1}, straight il{k+2}
    exits = {
        ARM_NAMES[k]: {"right": f"o{(k - 1) % 4}", "straight": f"o{(k + 2) % 4}", "left": f"o{(k + 1) % 4}"}
        for k in range(4)
    }
    junction = frozenset((f"ir{k}", f"il{j}") for k in range(4) for j in range(4) if j != k)
    approaches: dict[tuple[str, str], tuple[int, int]] = {}
    for k in range(4):
        approaches[(f"o{k}", f"ir{k}")] = (k + 1, 0)
        approaches[(f"il{k}", f"o{k}")] = (0, k + 1)
    crosswalks, sidewalks = [], []
    for k in range(4):
        u, n = ARM_OUT[k], _left(ARM_OUT[k])
        d, h, w = CROSSWALK_DISTANCE_M, CROSSWALK_WIDTH_M / 2, SIDEWALK_BAND_M[0]
        poly = np.array([d * u - h * u - w * n, d * u + h * u - w * n, d * u + h * u + w * n, d * u - h * u + w * n])
        kerbs = np.array([d * u + WALK_OFFSET_M * n, d * u - WALK_OFFSET_M * n])
        crosswalks.append(Crosswalk(k, _ccw(poly), kerbs, k + 1))
        for side in (1.0, -1.0):
            a, b = SIDEWALK_BAND_M
            strip = np.array([
                INTERSECTION_OUTER_M * u + side * a * n, INTERSECTION_ARM_END_M * u + side * a * n,
                INTERSECTION_ARM_END_M * u + side * b * n, INTERSECTION_OUTER_M * u + side * b * n,
            ])
            sidewalks.append(_ccw(strip))
        # the corner to the left of arm k (each corner once): a quarter disc around the
        # kerb's centre of curvature, inside highway-env's right-turn lane (radius 7..11)
        corner = INTERSECTION_OUTER_M * (u + n)
        radius = INTERSECTION_OUTER_M - SIDEWALK_BAND_M[0]
        arc = arc_points(corner, corner - radius * n, corner - radius * u, 8)
        sidewalks.append(_ccw(np.vstack([corner[None], arc])))
    return RoadLayout(
        name="intersection", network=net, entries=entries, exits=exits,
        traffic_entries=tuple(ARM_NAMES), junction_roads=junction, approaches=approaches,
        crosswalks=crosswalks, sidewalks=sidewalks,
        walk_paths=intersection_walks(ARM_OUT, CROSSWALK_DISTANCE_M, WALK_OFFSET_M, INTERSECTION_OUTER_M, 60.0),
        right_of_way=config.right_of_way,
    )


def _ccw(poly: np.ndarray) -> np.ndarray:
    """The polygon with counter-clockwise vertex order (positive signed area)."""
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    return poly if area > 0 else poly[::-1].copy()


def _world_lane(start: tuple[float, float], end: tuple[float, float], lines, width: float = LANE_WIDTH_M) -> StraightLane:
    """A highway-env straight lane from world-frame end points."""
    return StraightLane(world_to_hw_xy(np.array(start)), world_to_hw_xy(np.array(end)), width=width, line_types=lines)


# --------------------------------------------------------------------------- mid-block crossing
MIDBLOCK_KERB_M = 6.5  # [m] kerb line: two 4 m lanes plus a 2.5 m parking strip each side
MIDBLOCK_SIDEWALK_M = (7.0, 10.0)  # [m] lateral extent of the sidewalks
MIDBLOCK_WALK_M = 8.0  # [m] walking line on the sidewalks
MIDBLOCK_WAIT_M = 7.0  # [m] where people wait to cross


@register_network("midblock")
def midblock(config: WorldConfig) -> RoadLayout:
    """A straight two-lane, two-way street with a mid-block crosswalk at x = 0."""
    half = config.road_length_m / 2
    net = RoadNetwork()
    c, s = LineType.CONTINUOUS_LINE, LineType.STRIPED
    # right-hand traffic: eastbound on the south half (y = -2), westbound on the north half
    net.add_lane("wi", "eo", _world_lane((-half, -2.0), (half, -2.0), (s, c)))
    net.add_lane("ei", "wo", _world_lane((half, 2.0), (-half, 2.0), (s, c)))
    h, k = CROSSWALK_WIDTH_M / 2, MIDBLOCK_KERB_M
    cw = Crosswalk(0, _ccw(np.array([[-h, -k], [h, -k], [h, k], [-h, k]])), np.array([[0.0, -MIDBLOCK_WAIT_M], [0.0, MIDBLOCK_WAIT_M]]), 1)
    a, b = MIDBLOCK_SIDEWALK_M
    sidewalks = [_ccw(np.array([[-half, sgn * a], [half, sgn * a], [half, sgn * b], [-half, sgn * b]])) for sgn in (1.0, -1.0)]
    return RoadLayout(
        name="midblock", network=net,
        entries={"west": ("wi", "eo", 0), "east": ("ei", "wo", 0)},
        exits={"west": {"straight": "eo"}, "east": {"straight": "wo"}},
        traffic_entries=("west", "east"), junction_roads=frozenset(),
        approaches={("wi", "eo"): (1, 2), ("ei", "wo"): (2, 1)},
        crosswalks=[cw], sidewalks=sidewalks,
        paved=[_ccw(np.array([[-half, sgn * LANE_WIDTH_M], [half, sgn * LANE_WIDTH_M],
                              [half, sgn * MIDBLOCK_KERB_M], [-half, sgn * MIDBLOCK_KERB_M]])) for sgn in (1.0, -1.0)],
        walk_paths=midblock_walks(MIDBLOCK_WAIT_M, MIDBLOCK_WALK_M),
        right_of_way=False,
    )


# --------------------------------------------------------------------------- highway-env's other networks
@register_network("highway")
def highway(config: WorldConfig) -> RoadLayout:
    """highway-env's straight multi-lane highway (highway-v0), ``config.lanes`` wide."""
    net = RoadNetwork.straight_road_network(config.lanes, length=config.road_length_m, speed_limit=config.speed_limit_mps)
    entries = {f"lane{i}": ("0", "1", i) for i in range(config.lanes)}
    return RoadLayout(
        name="highway", network=net, entries=entries,
        exits={name: {"straight": "1"} for name in entries},
        traffic_entries=tuple(entries), junction_roads=frozenset(),
        approaches={("0", "1"): (1, 0)}, right_of_way=False,
    )


@register_network("merge")
def merge(config: WorldConfig) -> RoadLayout:
    """highway-env's highway with an on-ramp merging from the right (merge-v0)."""
    net = _highway_env_network(MergeEnv)
    entries = {"main-left": ("a", "b", 0), "main-right": ("a", "b", 1), "ramp": ("j", "k", 0)}
    return RoadLayout(
        name="merge", network=net, entries=entries,
        exits={name: {"straight": "d"} for name in entries},
        traffic_entries=("main-left", "main-right", "main-right", "ramp"),
        junction_roads=frozenset(),
        approaches={("a", "b"): (1, 0), ("j", "k"): (2, 0), ("c", "d"): (0, 1)},
        right_of_way=config.right_of_way,
    )


ROUNDABOUT_ARMS = ("south", "east", "north", "west")  # counter-clockwise in the world frame


@register_network("roundabout")
def roundabout(config: WorldConfig) -> RoadLayout:
    """highway-env's two-lane roundabout with four arms (roundabout-v0)."""
    net = _highway_env_network(RoundaboutEnv)
    letter = {name: name[0] for name in ROUNDABOUT_ARMS}
    entries = {name: (f"{letter[name]}er", f"{letter[name]}es", 0) for name in ROUNDABOUT_ARMS}
    exits = {}
    for i, name in enumerate(ROUNDABOUT_ARMS):
        # counter-clockwise traffic: the first exit is a right turn, the third a left
        exits[name] = {
            m: f"{letter[ROUNDABOUT_ARMS[(i + j) % 4]]}xr" for j, m in ((1, "right"), (2, "straight"), (3, "left"))
        }
    outer = {(f"{c}er", f"{c}es") for c in "senw"} | {(f"{c}xs", f"{c}xr") for c in "senw"}
    roads = {(a, b) for a, tos in net.graph.items() for b in tos}
    ring = {("se", "ex"), ("ex", "ee"), ("ee", "nx"), ("nx", "ne"), ("ne", "wx"), ("wx", "we"), ("we", "sx"), ("sx", "se")}
    for a, b in ring:  # traffic on the ring has right of way over traffic entering it
        for lane in net.graph[a][b]:
            lane.priority = 1
    approaches = {}
    for i, c in enumerate("senw"):
        approaches[(f"{c}er", f"{c}es")] = (i + 1, 0)
        approaches[(f"{c}xs", f"{c}xr")] = (0, i + 1)
    return RoadLayout(
        name="roundabout", network=net, entries=entries, exits=exits,
        traffic_entries=ROUNDABOUT_ARMS, junction_roads=frozenset(roads - outer),
        approaches=approaches, right_of_way=config.right_of_way,
    )
