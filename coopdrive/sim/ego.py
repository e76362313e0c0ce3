"""The ego vehicles: highway-env's plain ``Vehicle`` (a kinematic bicycle that keeps the
command it is given), steered by the project's plan follower (:mod:`coopdrive.sim.pursuit`).

highway-env's ``MDPVehicle`` and ``IDMVehicle`` overwrite any steering/acceleration
command on the next ``road.act()``; a plain ``Vehicle`` does not, which is why the ego is
one. The world converts the follower's world-frame steering (positive = left) to
highway-env's sign through :mod:`coopdrive.sim.frames`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.vehicle.kinematics import Vehicle

from coopdrive.config import ConfigError
from coopdrive.sim.config import EgoConfig
from coopdrive.sim.frames import hw_to_world_heading, hw_to_world_xy, world_to_hw_steering
from coopdrive.sim.routes import NavCommand, Route
from coopdrive.sim.pursuit import PlanFollower
from coopdrive.sim.traffic import FastLaneMixin

ARRIVED_MARGIN_M = 15.0  # [m] an ego within this of its route's end has arrived
OFF_ROAD_MARGIN_M = 0.5  # [m] lateral slack beyond the lane edge before the ego counts as off-road


@dataclass(frozen=True)
class EgoStatus:
    """What happened to one ego so far in the episode (flags stay set once raised)."""

    crashed: bool  # hit anything: another vehicle, a pedestrian or cyclist, or an occluder
    hit: str  # what it hit first: "", "vehicle", "vru" or "occluder"
    off_road: bool  # its centre is off every lane now
    arrived: bool  # it reached the end of its route
    progress_m: float  # [m] arc length along its route
    route_length_m: float  # [m]
    lateral_offset_m: float  # [m] from the route centreline, left positive
    nav: NavCommand  # the navigation command now


class EgoVehicle(FastLaneMixin, Vehicle):
    """A controllable ego: plain highway-env Vehicle + route + plan follower."""

    def __init__(self, road, position_hw: np.ndarray, heading_hw: float, speed: float,
                 lane_index, itinerary: Route, config: EgoConfig, uid: int, name: str):
        self.LENGTH, self.WIDTH = float(config.size_m[0]), float(config.size_m[1])  # wheelbase = length
        self.height = float(config.size_m[2])
        self.uid, self.name = uid, name
        self.itinerary = itinerary
        super().__init__(road, position_hw, heading_hw, speed)
        self.lane_index, self.lane = lane_index, road.network.get_lane(lane_index)
        self.diagonal = float(np.hypot(self.LENGTH, self.WIDTH))
        self.follower = PlanFollower(config.controller, wheelbase_m=self.LENGTH)
        self.hit_kind = ""
        self.arrived = False
        self.yield_stop_s = np.inf  # [m] route arc length where right of way says stop (a hint)
        self.stop_gap = np.inf  # [m] front bumper to the nearest required stop (a hint)
        self.crosswalk_gap = np.inf  # [m] the part of it for people on a crosswalk ...
        self.yield_gap = np.inf  # [m] ... and the part for right of way
        self.stop_hard = False  # the yield stop is for someone standing in its way (a hint)
        self.on_state_update()

    # ------------------------------------------------------------------ world-frame state
    @property
    def world_xy(self) -> np.ndarray:
        return hw_to_world_xy(self.position)

    @property
    def world_heading(self) -> float:
        return float(hw_to_world_heading(self.heading))

    def apply(self, steering: float, acceleration: float) -> None:
        """Command a world-frame steering angle [rad] (left positive) and acceleration [m/s^2]."""
        self.act({"steering": world_to_hw_steering(steering), "acceleration": float(acceleration)})

    def drive(self, time_s: float) -> None:
        """One follower update: follow the latest plan (crashed egos brake, see Vehicle.clip_actions)."""
        steering, accel = self.follower.control(self.world_xy, self.world_heading, self.speed, time_s)
        self.apply(steering, accel)

    def step(self, dt: float) -> None:
        self.kinematics_step(dt)

    def predict_trajectory_constant_speed(self, times: np.ndarray):
        """Straight-line constant-speed prediction; highway-env's version deep-copies the road."""
        pos = self.position[None, :] + self.speed * np.asarray(times)[:, None] * self.direction[None, :]
        return list(pos), [self.heading] * len(times)

    def status(self) -> EgoStatus:
        s, lat = self.itinerary.project(self.world_xy)
        self.arrived = self.arrived or s >= self.itinerary.length - ARRIVED_MARGIN_M
        off = not (abs(self.lane_lat) <= self.lane.width_at(self.lane_s) / 2 + OFF_ROAD_MARGIN_M
                   and -self.LENGTH <= self.lane_s <= self.lane.length + self.LENGTH)
        return EgoStatus(
            crashed=bool(self.crashed), hit=self.hit_kind, off_road=bool(off), arrived=bool(self.arrived),
            progress_m=float(s), route_length_m=self.itinerary.length, lateral_offset_m=float(lat),
            nav=self.itinerary.command_at(s),
        )


# --------------------------------------------------------------------------- where egos start
EGO_SPACING_M = 12.0  # [m] least distance between egos starting on the same lane


def check_egos(egos: tuple[EgoConfig, ...], layout) -> None:
    """Every ego's entry and maneuver must exist in the layout (or be "random")."""
    entries = layout.entries
    for k, cfg in enumerate(egos):
        if cfg.entry != "random" and cfg.entry not in entries:
            raise ConfigError(f"egos.{k}: entry {cfg.entry!r} is not one of {sorted(entries)} "
                              f"of the {layout.name!r} network (or 'random')")
        names = [cfg.entry] if cfg.entry != "random" else list(entries)
        if cfg.maneuver != "random" and not any(cfg.maneuver in layout.exits[e] for e in names):
            raise ConfigError(f"egos.{k}: maneuver {cfg.maneuver!r} is not possible from {names}; "
                              f"possible: {sorted(set().union(*(layout.exits[e] for e in names)))}")


def choose_starts(egos: tuple[EgoConfig, ...], layout, routes, rng: np.random.Generator) -> list:
    """Per ego, drawn from ``rng``: (config, entry lane, route, start arc length [m], speed [m/s]).

    Random entries go to distinct approaches while there are free ones; egos sharing an
    entry lane start at least ``EGO_SPACING_M`` apart.
    """
    out, used_entries, used_starts = [], [], []
    entries = list(layout.entries)
    for cfg in egos:
        if cfg.entry == "random":
            entry = str(rng.choice([e for e in entries if e not in used_entries] or entries))
        else:
            entry = cfg.entry
        exits = layout.exits[entry]
        maneuver = str(rng.choice(sorted(exits))) if cfg.maneuver == "random" else cfg.maneuver
        if maneuver not in exits:
            raise ConfigError(f"egos: maneuver {maneuver!r} is not possible from {entry!r}; possible: {sorted(exits)}")
        lane_index = layout.entries[entry]
        itinerary = routes.route(lane_index, exits[maneuver])
        length = layout.lane(lane_index).length
        for _ in range(50):
            s = float(min(rng.uniform(*cfg.spawn_s_m), length - 1.0))
            if all(li != lane_index or abs(si - s) >= EGO_SPACING_M for li, si in used_starts):
                break
        used_entries.append(entry)
        used_starts.append((lane_index, s))
        out.append((cfg, lane_index, itinerary, s, float(rng.uniform(*cfg.speed_mps))))
    return out
