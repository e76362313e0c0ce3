"""The world simulator: highway-env's roads, vehicles and IDM/MOBIL traffic, plus
occluders, pedestrians and cyclists, and plan-following egos, on its own 10 Hz loop.

One :meth:`World.step` is a policy step of 0.5 s = 5 frames of 0.1 s. In each frame:
egos apply their plan follower's command (or a given control); traffic gets its stop points
(people on crosswalks; right of way every 0.5 s: :mod:`.regulation`); highway-env's vehicles
act and move; pedestrians and cyclists move; collisions are tested and crashes handled
(:mod:`.collisions`, :mod:`.crashes`). At the end of a step traffic
that has left is removed and new traffic may enter. Everything the outside sees is in
the world frame (sim/frames.py is the only converter) and every draw comes from
generators seeded by :meth:`World.reset`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from coopdrive.config import ConfigError
from coopdrive.conventions import FRAME_DT_S, FRAMES_PER_STEP
from coopdrive.sim.crashes import resolve_contacts
from coopdrive.sim.ego import EgoStatus, EgoVehicle, check_egos, choose_starts
from coopdrive.sim.frames import hw_to_world_heading, hw_to_world_xy
from coopdrive.sim.lanemap import ground_map, lane_map
from coopdrive.sim.occluders import check_off_lanes, path_blocked, place_occluders
from coopdrive.sim.roads import build_layout
from coopdrive.sim.routes import NavCommand, Route, RouteBook
from coopdrive.sim.regulation import TrafficRegulation
from coopdrive.sim.traffic import TrafficVehicle, WorldRoad
from coopdrive.sim.truth import ObjectClass, Occluder, Snapshot
from coopdrive.sim.vrus import VruPopulation

SPAWN_CLEARANCE_M = 15.0  # [m] a new vehicle needs this much room to everyone else (highway-env: 15)
SPAWN_S_M = 5.0  # [m] where new vehicles enter along their entry lane (highway-env: 5 + N(0, 1))
LEAVE_MARGIN_LENGTHS = 4.0  # vehicles this many lengths before their route's end leave (highway-env: 4)


@dataclass(frozen=True)
class VehicleArrays:
    """The world-frame state of ``road.vehicles`` (egos first, then traffic), one row
    per vehicle: what the regulation, the crash tests, the pedestrians and the snapshot
    all read in a frame, gathered once (:meth:`World._vehicle_arrays`)."""

    xy: np.ndarray  # (V, 2) [m]
    velocity: np.ndarray  # (V, 2) [m/s]
    heading: np.ndarray  # (V,) [rad], world frame
    speed: np.ndarray  # (V,) [m/s], highway-env's signed speed
    size: np.ndarray  # (V, 3) length, width, height [m]
    uid: np.ndarray  # (V,) int64


def world_streams(seed: int | None) -> list[np.random.Generator]:
    """The World's generators of ``reset(seed)``, in spawn order: traffic, pedestrians and
    cyclists, egos, occluders, spare."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(5)]


def episode_occluders(scenario, seed: int | None) -> tuple[Occluder, ...]:
    """The occluders ``World.reset(seed)`` places (the metrics rebuild a logged episode's
    static obstacles from the scenario and the World's seed)."""
    return place_occluders(scenario.occluders, world_streams(seed)[3])


class World:
    """A seeded traffic world built from a :class:`~coopdrive.scenario.ScenarioConfig`.

    Public state after :meth:`reset`: ``time_s``, ``occluders``, ``lane_map``,
    ``ground_map``, ``layout``; per ego (index i, agent name ``ego_names[i]``):
    :meth:`route`, :meth:`nav_command`, :meth:`ego_status`.
    """

    def __init__(self, scenario):
        self.scenario = scenario
        self.layout = build_layout(scenario.world)
        self.lane_map = lane_map(self.layout)
        self.ground_map = ground_map(self.layout)
        self.ego_names = tuple(f"ego_{i}" for i in range(len(scenario.egos)))
        self.occluders: tuple[Occluder, ...] = place_occluders(scenario.occluders, None)
        check_off_lanes(self.occluders, [(lane.key, lane.centreline) for lane in self.lane_map.vehicle_lanes()])
        templates = [p for p in self.layout.walk_paths if not path_blocked(p.points, self.occluders)]
        if (scenario.vrus.initial_pedestrians or scenario.vrus.initial_cyclists or scenario.vrus.pedestrian_rate_hz
                or scenario.vrus.cyclist_rate_hz) and not templates:
            raise ConfigError(f"vrus: the {scenario.world.network!r} network has no sidewalks or crosswalks; "
                              "set the pedestrian and cyclist counts and rates to 0")
        self.vrus = VruPopulation(scenario.vrus, templates, len(self.layout.crosswalks))
        check_egos(self.scenario.egos, self.layout)
        self.crosswalk_centers = np.array([c.polygon.mean(axis=0) for c in self.layout.crosswalks]).reshape(-1, 2)
        self.routes = RouteBook(self.layout)
        self.time_s = 0.0
        self.egos: list[EgoVehicle] = []
        self.traffic: list[TrafficVehicle] = []
        self.road: WorldRoad | None = None
        self._kin = self._fixed = self._snapshot_rows = None  # caches of _vehicle_arrays and snapshot
        self.regulation = TrafficRegulation(self)  # where each vehicle must stop, every frame

    def _measure_occluders(self) -> tuple[list[np.ndarray], np.ndarray]:
        """Occluder polygons and their (O, 4) bounds (x_min, y_min, x_max, y_max) [m]."""
        polys = [o.polygon for o in self.occluders]
        bounds = np.array([[*p.min(axis=0), *p.max(axis=0)] for p in polys]).reshape(-1, 4)
        return polys, bounds

    def route_crosswalks(self, route: Route) -> np.ndarray:
        """(K, 3) crosswalks along a route: (crosswalk id, entry s [m], exit s [m])."""
        return self.routes.crosswalks(route.lanes[0], route.destination)

    def keep_clear(self, route: Route) -> np.ndarray:
        """(K, 2) route arc lengths [m] of the crosswalks and junctions along a route, in
        order: where a vehicle must not stop ("don't block the box")."""
        crosswalks = self.route_crosswalks(route)[:, 1:].reshape(-1, 2)
        junctions = np.array([(m.s_start, m.s_end) for m in route.maneuvers]).reshape(-1, 2)
        keep = np.vstack([crosswalks, junctions])
        return keep[np.argsort(keep[:, 0])]

    def _new_uid(self) -> int:
        self._uid += 1
        return self._uid - 1

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None) -> Snapshot:
        """Start a new episode; the same seed gives the same episode, bit for bit."""
        sc = self.scenario
        self.rng_traffic, self.rng_vru, self.rng_ego, self.rng_occ, self.rng_spare = world_streams(seed)
        self._uid = 0
        self.time_s = 0.0
        self._frame_count = 0
        self.regulation.reset()
        self._kin = None
        self._fixed = None  # (road.vehicles list, its sizes, its ids): see _vehicle_arrays
        self._snapshot_rows = None  # (vehicle ids, VRU ids, per-row ids, classes, sizes): see snapshot
        self.occluders = place_occluders(sc.occluders, self.rng_occ)
        self.occluder_geometry = self._measure_occluders()
        self.road = WorldRoad(self.layout.network, self.rng_traffic)
        self.egos, self.traffic = [], []
        ego_plan = choose_starts(self.scenario.egos, self.layout, self.routes, self.rng_ego)  # before traffic: ids and routes do not depend on it
        for _ in range(len(sc.egos)):
            self._new_uid()  # egos own ids 0 .. n-1
        self.vrus.reset(self.rng_vru, self._new_uid)
        n = sc.traffic.initial_vehicles
        for i in range(n):
            self._spawn_traffic(along=float(np.linspace(0.0, 0.8, max(n, 1))[i]))
        for _ in range(int(round(sc.traffic.warmup_s / FRAME_DT_S))):
            self._frame(controls=None)
            if self._frame_count % FRAMES_PER_STEP == 0:
                self._end_of_step()
        self.time_s, self._frame_count = 0.0, 0
        for i, (cfg, lane_index, itinerary, s, v) in enumerate(ego_plan):
            lane = self.layout.lane(lane_index)
            ego = EgoVehicle(self.road, lane.position(s, 0.0), lane.heading_at(s), v, lane_index, itinerary,
                             cfg, uid=i, name=self.ego_names[i])
            ego.cw_key = (lane_index, itinerary.destination)
            self.egos.append(ego)
            clear = cfg.clear_radius_m
            self.traffic = [t for t in self.traffic if np.hypot(*(t.position - ego.position)) >= clear]
        self.road.vehicles = list(self.egos) + list(self.traffic)
        self._kin = None
        return self.snapshot()

    def _spawn_traffic(self, along: float | None = None) -> None:
        """One vehicle on a random entry: at fraction ``along`` of the entry lane at reset,
        else at its start; dropped if it would start too close to anyone."""
        tc = self.scenario.traffic
        if len(self.traffic) >= tc.max_vehicles:
            return
        rng = self.rng_traffic
        entry = str(rng.choice(self.layout.traffic_entries))
        maneuver = str(rng.choice(sorted(self.layout.exits[entry])))
        lane_index = self.layout.entries[entry]
        if entry.startswith("lane"):  # multi-lane roads: any lane of the entry road
            lanes = self.layout.network.graph[lane_index[0]][lane_index[1]]
            lane_index = (lane_index[0], lane_index[1], int(rng.integers(len(lanes))))
        lane = self.layout.lane(lane_index)
        s = (along * lane.length if along is not None else 0.0) + SPAWN_S_M + float(rng.normal())
        truck = bool(rng.random() < tc.truck_share)
        speed = float(rng.uniform(*tc.initial_speed_mps))
        desired = float(self.scenario.world.speed_limit_mps * rng.uniform(0.85, 1.0))
        self.add_traffic(lane_index, maneuver, s, speed, truck=truck, desired_mps=desired, entry=entry,
                         clearance_m=SPAWN_CLEARANCE_M)

    def add_traffic(self, lane_index, maneuver: str, s_m: float, speed_mps: float, truck: bool = False,
                    desired_mps: float | None = None, entry: str | None = None,
                    clearance_m: float = 0.0) -> TrafficVehicle | None:
        """Place one background vehicle ``s_m`` metres along ``lane_index`` (an entry lane)
        doing ``maneuver``; None if someone is closer than ``clearance_m`` [m]."""
        tc = self.scenario.traffic
        entry = entry or next(e for e, li in self.layout.entries.items() if li[:2] == lane_index[:2])
        destination = self.layout.exits[entry][maneuver]
        lane = self.layout.lane(lane_index)
        s = float(np.clip(s_m, 0.0, lane.length - 1.0))
        size = tc.truck_size_m if truck else tc.car_size_m
        position = lane.position(s, 0.0)
        others = [v.position for v in self.traffic] + [v.position for v in self.egos]
        if clearance_m and others and np.hypot(*(np.array(others) - position).T).min() < clearance_m + (size[0] - 5.0):
            return None
        desired = self.scenario.world.speed_limit_mps if desired_mps is None else desired_mps
        v = TrafficVehicle(self.road, position, lane.heading_at(s), speed_mps, lane_index,
                           self.routes.route(lane_index, destination), tc, size, desired, uid=self._new_uid())
        v.cw_key = (lane_index, destination)
        v.keep_clear = self.keep_clear(v.itinerary)
        v.randomize_behavior()
        self.traffic.append(v)
        self.road.vehicles = list(self.egos) + list(self.traffic)
        self._kin = None
        return v

    def add_vru(self, template: int, s_m: float, kind: ObjectClass = ObjectClass.PEDESTRIAN, speed_mps: float = 1.3,
                wait_s: float = 0.0, dart: bool = False) -> int:
        """Place a pedestrian or cyclist on walking path ``template`` (an index into
        ``vrus.templates``) at arc length ``s_m`` [m]; returns its id."""
        uid = self._new_uid()
        self.vrus.add(uid, kind, template, s_m, speed=speed_mps, wait_s=wait_s, dart=dart)
        return uid

    # ------------------------------------------------------------------ stepping
    def step(self, plans: Sequence[np.ndarray | None] | dict | np.ndarray | None = None,
             controls: Sequence[tuple[float, float]] | np.ndarray | None = None,
             on_frame: Callable[[Snapshot], None] | None = None) -> Snapshot:
        """One policy step (0.5 s): adopt new plans, run 5 frames, return the snapshot.

        ``plans``: per ego (sequence, (n_egos, 6, 2) array, or dict by agent name), step-wise
        displacements (6, 2) [m] in the ego frame now, or None to keep following the last
        plan. ``controls``: per ego (steering [rad], left positive; acceleration [m/s^2])
        held for the 5 frames instead of the plan follower. ``on_frame`` is called with the
        snapshot after every frame (10 Hz sensors).
        """
        if self.road is None:
            raise RuntimeError("call World.reset(seed) before World.step")
        if isinstance(plans, dict):
            unknown = sorted(set(plans) - set(self.ego_names))
            if unknown:
                raise KeyError(f"unknown agents {unknown}; egos are {list(self.ego_names)}")
            plans = [plans.get(name) for name in self.ego_names]
        if plans is not None:
            if len(plans) != len(self.egos):
                raise ValueError(f"{len(plans)} plans for {len(self.egos)} egos")
            for ego, plan in zip(self.egos, plans):
                if plan is not None:
                    ego.follower.set_plan(plan, ego.world_xy, ego.world_heading, self.time_s)
        if controls is not None and len(controls) != len(self.egos):
            raise ValueError(f"{len(controls)} controls for {len(self.egos)} egos")
        for _ in range(FRAMES_PER_STEP):
            self._frame(controls)
            if on_frame is not None:
                on_frame(self.snapshot())
        self._end_of_step()
        return self.snapshot()

    def invalidate_kinematics(self) -> None:
        """A vehicle moved or stopped outside highway-env's step: recompute the cache."""
        self._kin = None

    def _frame(self, controls) -> None:
        for i, ego in enumerate(self.egos):
            if controls is not None:
                ego.apply(float(controls[i][0]), float(controls[i][1]))
            else:
                ego.drive(self.time_s)
        if self.layout.right_of_way and self._frame_count % FRAMES_PER_STEP == 0:
            self.regulation.right_of_way()
        self.regulation.stop_gaps()
        self.regulation.watch_egos()
        before = [v.position.copy() for v in self.road.vehicles]
        self.road.act()
        self.road.step(FRAME_DT_S)
        self._kin = None  # vehicles moved: recompute their world-frame state once
        va = self._vehicle_arrays()
        self.vrus.step(FRAME_DT_S, self.rng_vru, self._new_uid, self.crosswalk_centers, va.xy, va.velocity,
                       vehicle_heading=va.heading, vehicle_size=va.size[:, :2])
        resolve_contacts(self, before)
        for v in self.traffic:
            if v.crashed:
                v.crashed_time_s += FRAME_DT_S
        self.time_s += FRAME_DT_S
        self._frame_count += 1

    def vehicle_kinematics(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions (V, 2) [m] and velocities (V, 2) [m/s] of road.vehicles (cached
        until the vehicles move or the list changes: :meth:`invalidate_kinematics`)."""
        va = self._vehicle_arrays()
        return va.xy, va.velocity

    def _vehicle_arrays(self) -> VehicleArrays:
        """The world-frame state of ``road.vehicles``, gathered from the vehicle objects once
        per change (cached until the vehicles move or the list changes:
        :meth:`invalidate_kinematics`). Sizes and ids only change with the list itself
        (the World replaces ``road.vehicles`` whenever someone enters or leaves), so they are
        gathered once per list and shared by its frames' arrays (nobody writes to them)."""
        vs = self.road.vehicles
        if self._kin is not None and self._kin[0] == len(vs):
            return self._kin[1]
        if self._fixed is None or self._fixed[0] is not vs or len(self._fixed[2]) != len(vs):
            size = np.array([(v.LENGTH, v.WIDTH, v.height) for v in vs], dtype=np.float64).reshape(-1, 3)
            self._fixed = (vs, size, np.array([v.uid for v in vs], dtype=np.int64))
        _, size, uid = self._fixed
        if not vs:
            z2 = np.zeros((0, 2))
            va = VehicleArrays(z2, z2, np.zeros(0), np.zeros(0), size, uid)
        else:
            state = np.array([(v.position[0], v.position[1], v.heading, v.speed) for v in vs],
                             dtype=np.float64)  # highway-env frame
            heading = state[:, 2]
            xy = hw_to_world_xy(state[:, :2])
            vel = state[:, 3:4] * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
            vel[:, 1] *= -1.0  # hw_to_world_xy's flip, in place on the new array
            va = VehicleArrays(xy, vel, hw_to_world_heading(heading), state[:, 3], size, uid)
        self._kin = (len(vs), va)
        return va

    def _end_of_step(self) -> None:
        tc = self.scenario.traffic
        keep = []
        for v in self.traffic:
            leaving = v.route_progress >= v.itinerary.length - LEAVE_MARGIN_LENGTHS * v.LENGTH
            if not leaving and v.crashed_time_s < tc.crash_clear_s:
                keep.append(v)
        self.traffic = keep
        self.road.vehicles = list(self.egos) + list(self.traffic)
        self._kin = None
        if self.rng_traffic.random() < tc.spawn_probability:
            self._spawn_traffic()

    # ------------------------------------------------------------------ outputs
    def snapshot(self) -> Snapshot:
        """Ground truth of every road user now: egos first, then traffic, then VRUs."""
        va = self._vehicle_arrays()
        p_xy, p_h, p_v, p_size = self.vrus.state()
        rows = self._snapshot_rows
        if rows is None or rows[0] is not va.uid or rows[1] is not self.vrus.uid:
            # ids, classes and sizes change only when someone enters or leaves (new id
            # arrays then): gathered once per change, copied into every snapshot
            size = np.concatenate([va.size, p_size])
            rows = self._snapshot_rows = (
                va.uid, self.vrus.uid, np.concatenate([va.uid, self.vrus.uid]).astype(np.int64, copy=False),
                np.concatenate([np.full(len(va.uid), ObjectClass.VEHICLE, dtype=np.int8), self.vrus.cls]
                               ).astype(np.int8, copy=False),
                size[:, 0].copy(), size[:, 1].copy(), size[:, 2].copy())
        _, _, ids, classes, length, width, height = rows
        # every array new (copy or concatenate): a snapshot shares nothing with the world
        return Snapshot(
            time_s=round(self.time_s, 9),
            ids=ids.copy(),
            classes=classes.copy(),
            # concatenate makes new arrays: astype only converts (copy=False), it never copies again
            position=np.concatenate([va.xy, p_xy]).astype(np.float64, copy=False),
            heading=np.concatenate([va.heading, p_h]).astype(np.float64, copy=False),
            velocity=np.concatenate([va.velocity, p_v[:, None] * np.stack([np.cos(p_h), np.sin(p_h)], -1)]
                                    ).astype(np.float64, copy=False),
            length=length.copy(),
            width=width.copy(),
            height=height.copy(),
            ego_rows=tuple(range(len(self.egos))),
        )

    @property
    def right_of_way_decisions(self) -> frozenset:
        """The latest right-of-way check's (yielder uid, other uid) pairs."""
        return self.regulation.yields

    @property
    def done(self) -> bool:
        """The episode's time is up (``world.duration_s``)."""
        return self.time_s >= self.scenario.world.duration_s - 1e-9

    def route(self, i: int) -> Route:
        return self.egos[i].itinerary

    def nav_command(self, i: int) -> NavCommand:
        """Navigation command of ego ``i`` from its route (never from its future motion)."""
        return self.ego_status(i).nav

    def ego_status(self, i: int) -> EgoStatus:
        return self.egos[i].status()

    def ego_pose(self, i: int) -> tuple[np.ndarray, float, float]:
        """World position (2,) [m], heading [rad] and speed [m/s] of ego ``i``."""
        e = self.egos[i]
        return e.world_xy, e.world_heading, float(e.speed)

    def render(self, overlays=None, size_px: int = 600, view_m: float | None = None,
               center: tuple[float, float] | None = None) -> np.ndarray:
        """Top-down debug image (H, W, 3) uint8; see :func:`coopdrive.sim.render.render_world`."""
        from coopdrive.sim.render import render_world

        return render_world(self, overlays=overlays, size_px=size_px, view_m=view_m, center=center)
