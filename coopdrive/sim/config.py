"""Settings of the world simulator: road network, traffic, occluders, pedestrians and
cyclists, and the ego vehicles with their plan follower.

Frozen dataclasses filled from the scenario presets (``envs/*.toml``) by
:func:`coopdrive.config.from_dict`; :mod:`coopdrive.scenario` composes them with the
sensor and V2X sections. All positions are in the world frame (x east, y north, metres)
with the intersection's or road's centre at the origin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from coopdrive.config import check
from coopdrive.conventions import DEFAULT_GEO_ORIGIN_ALT_M, DEFAULT_GEO_ORIGIN_DEG
# still read from here by eval.py and expert_world.py; its home is conventions

NetworkKind = Literal["intersection", "midblock", "highway", "merge", "roundabout"]
OccluderKind = Literal["building", "parked_truck", "parked_car", "wall", "hedge"]
Maneuver = Literal["random", "left", "straight", "right"]


def _range_ok(r: tuple[float, float], low: float = 0.0) -> bool:
    return low <= r[0] <= r[1] and math.isfinite(r[1])


@dataclass(frozen=True)
class WorldConfig:
    """The road network and the episode clock."""

    network: NetworkKind = "intersection"  # which road network builder (sim/roads.py)
    duration_s: float = 20.0  # [s] episode length; the world reports time-out after it
    speed_limit_mps: float = 10.0  # [m/s] speed limit of every lane (highway-env's intersection: 10)
    lanes: int = 1  # [1] lanes per direction (highway network only; the others have their own)
    road_length_m: float = 400.0  # [m] length of the straight road (highway and midblock networks)
    right_of_way: bool = True  # traffic resolves crossing conflicts by lane priority (every 0.5 s)
    geo_origin_deg: tuple[float, float] = DEFAULT_GEO_ORIGIN_DEG  # (lat, lon) [deg] of the world origin (Mcity, Ann Arbor)
    geo_origin_alt_m: float = DEFAULT_GEO_ORIGIN_ALT_M  # [m] ellipsoidal height of the origin

    def __post_init__(self) -> None:
        check(1.0 <= self.duration_s <= 3600.0, "duration_s", self.duration_s, "1 <= duration_s <= 3600")
        check(1.0 <= self.speed_limit_mps <= 45.0, "speed_limit_mps", self.speed_limit_mps, "1..45")
        check(1 <= self.lanes <= 6, "lanes", self.lanes, "1..6")
        check(100.0 <= self.road_length_m <= 10000.0, "road_length_m", self.road_length_m, "100..10000")
        lat, lon = self.geo_origin_deg
        check(-90 <= lat <= 90 and -180 <= lon <= 180, "geo_origin_deg", self.geo_origin_deg, "(lat, lon) in degrees")


@dataclass(frozen=True)
class TrafficConfig:
    """IDM/MOBIL background traffic (highway-env's IDMVehicle, per-world parameters)."""

    initial_vehicles: int = 10  # [1] vehicles placed at reset (highway-env's intersection: 10)
    spawn_probability: float = 0.6  # [1] chance per 0.5 s step that one vehicle enters (highway-env: 0.6)
    max_vehicles: int = 24  # [1] cap on simultaneous traffic vehicles
    warmup_s: float = 3.0  # [s] traffic simulated before the egos appear (highway-env: 3 s)
    initial_speed_mps: tuple[float, float] = (7.0, 9.0)  # [m/s] range of entry speeds
    truck_share: float = 0.0  # [1] share of vehicles that are trucks
    truck_size_m: tuple[float, float, float] = (10.0, 2.5, 3.5)  # [m] truck length, width, height
    car_size_m: tuple[float, float, float] = (5.0, 2.0, 1.5)  # [m] car length, width, height
    distance_wanted_m: float = 7.0  # [m] IDM jam distance, centre to centre for cars (highway-env's intersection: 7)
    time_wanted_s: float = 1.5  # [s] IDM desired time gap
    comfort_acc_max: float = 6.0  # [m/s^2] IDM acceleration (highway-env's intersection: 6)
    comfort_acc_min: float = -3.0  # [m/s^2] IDM comfortable deceleration (highway-env's intersection: -3)
    politeness: float = 0.0  # [1] MOBIL politeness
    crosswalk_yield: bool = True  # vehicles stop for pedestrians and cyclists on crosswalks
    crash_clear_s: float = 5.0  # [s] crashed traffic vehicles are removed after this long

    def __post_init__(self) -> None:
        check(0 <= self.initial_vehicles <= 200, "initial_vehicles", self.initial_vehicles, "0..200")
        check(0.0 <= self.spawn_probability <= 1.0, "spawn_probability", self.spawn_probability, "0..1")
        check(0 <= self.max_vehicles <= 300, "max_vehicles", self.max_vehicles, "0..300")
        check(0.0 <= self.warmup_s <= 60.0, "warmup_s", self.warmup_s, "0..60")
        check(_range_ok(self.initial_speed_mps), "initial_speed_mps", self.initial_speed_mps, "0 <= min <= max")
        check(0.0 <= self.truck_share <= 1.0, "truck_share", self.truck_share, "0..1")
        for name in ("truck_size_m", "car_size_m"):
            check(all(v > 0 for v in getattr(self, name)), name, getattr(self, name), "positive sizes")
        check(self.distance_wanted_m > 0, "distance_wanted_m", self.distance_wanted_m, "> 0")
        check(self.time_wanted_s >= 0, "time_wanted_s", self.time_wanted_s, ">= 0")
        check(self.comfort_acc_max > 0, "comfort_acc_max", self.comfort_acc_max, "> 0")
        check(self.comfort_acc_min < 0, "comfort_acc_min", self.comfort_acc_min, "< 0")
        check(0.0 <= self.politeness <= 1.0, "politeness", self.politeness, "0..1")
        check(self.crash_clear_s > 0, "crash_clear_s", self.crash_clear_s, "> 0")


@dataclass(frozen=True)
class OccluderConfig:
    """One static occluder: an oriented box (centre, size, heading) or explicit vertices."""

    kind: OccluderKind = "building"
    center: tuple[float, float] = (0.0, 0.0)  # [m] world frame
    size: tuple[float, float] = (10.0, 10.0)  # [m] (along the heading, across)
    heading_deg: float = 0.0  # [deg] counter-clockwise from east
    height_m: float = 10.0  # [m] above ground
    polygon: tuple[tuple[float, float], ...] = ()  # [m] convex vertices; replaces center/size/heading when given
    jitter_m: float = 0.0  # [m] seeded random shift along the heading at each reset (parked vehicles)
    mirror: Literal["none", "x", "y", "xy", "corners"] = "none"  # also place mirrored copies

    def __post_init__(self) -> None:
        check(all(v > 0 for v in self.size), "size", self.size, "positive (length, width)")
        check(0.1 <= self.height_m <= 500, "height_m", self.height_m, "0.1..500")
        check(len(self.polygon) == 0 or len(self.polygon) >= 3, "polygon", self.polygon, "empty or >= 3 vertices")
        check(self.jitter_m >= 0, "jitter_m", self.jitter_m, ">= 0")


@dataclass(frozen=True)
class VruConfig:
    """Pedestrians and cyclists walking or riding along sidewalks and over crosswalks."""

    initial_pedestrians: int = 4  # [1] pedestrians present at reset
    initial_cyclists: int = 0  # [1] cyclists present at reset
    pedestrian_rate_hz: float = 0.15  # [1/s] mean arrivals (Poisson) of new pedestrians
    cyclist_rate_hz: float = 0.0  # [1/s] mean arrivals of new cyclists
    max_vrus: int = 16  # [1] cap on simultaneous pedestrians and cyclists
    walk_speed_mps: tuple[float, float] = (1.0, 1.6)  # [m/s] range of walking speeds
    ride_speed_mps: tuple[float, float] = (3.0, 5.0)  # [m/s] range of riding speeds
    wait_s: tuple[float, float] = (0.5, 4.0)  # [s] range of waits at the kerb before crossing
    cross_probability: float = 0.8  # [1] share of VRUs whose walk includes a crossing
    hurry_probability: float = 0.2  # [1] share of crossings done in a hurry
    hurry_factor: float = 1.8  # [1] speed multiplier when hurrying
    dart_probability: float = 0.15  # [1] share that step out from behind an occluder without waiting
    pedestrian_size_m: tuple[float, float, float] = (0.5, 0.5, 1.75)  # [m] length, width, height
    cyclist_size_m: tuple[float, float, float] = (1.8, 0.6, 1.7)  # [m] length, width, height

    def __post_init__(self) -> None:
        for name in ("initial_pedestrians", "initial_cyclists", "max_vrus"):
            check(0 <= getattr(self, name) <= 200, name, getattr(self, name), "0..200")
        for name in ("pedestrian_rate_hz", "cyclist_rate_hz"):
            check(0.0 <= getattr(self, name) <= 10.0, name, getattr(self, name), "0..10")
        check(_range_ok(self.walk_speed_mps, 0.1), "walk_speed_mps", self.walk_speed_mps, "0.1 <= min <= max")
        check(_range_ok(self.ride_speed_mps, 0.5), "ride_speed_mps", self.ride_speed_mps, "0.5 <= min <= max")
        check(_range_ok(self.wait_s), "wait_s", self.wait_s, "0 <= min <= max")
        for name in ("cross_probability", "hurry_probability", "dart_probability"):
            check(0.0 <= getattr(self, name) <= 1.0, name, getattr(self, name), "0..1")
        check(1.0 <= self.hurry_factor <= 4.0, "hurry_factor", self.hurry_factor, "1..4")


@dataclass(frozen=True)
class ControllerConfig:
    """The ego's plan follower (:mod:`coopdrive.sim.pursuit`): pure pursuit for steering, PI for speed (10 Hz)."""

    lookahead_min_m: float = 3.0  # [m] pure-pursuit lookahead at standstill
    lookahead_gain_s: float = 0.6  # [s] lookahead grows by speed times this
    kp_speed: float = 1.5  # [1/s] speed error -> acceleration
    ki_speed: float = 0.3  # [1/s^2] integral of the speed error -> acceleration
    kp_position_s: float = 0.8  # [1/s] along-track position error -> speed correction
    max_accel: float = 3.0  # [m/s^2]
    max_decel: float = 7.0  # [m/s^2] braking limit (positive number)
    max_steering_deg: float = 40.0  # [deg] front-wheel angle limit
    stop_speed_mps: float = 0.2  # [m/s] a plan slower than this holds the brake

    def __post_init__(self) -> None:
        check(self.lookahead_min_m > 0, "lookahead_min_m", self.lookahead_min_m, "> 0")
        check(self.lookahead_gain_s >= 0, "lookahead_gain_s", self.lookahead_gain_s, ">= 0")
        for name in ("kp_speed", "ki_speed", "kp_position_s", "max_accel", "max_decel"):
            check(getattr(self, name) >= 0, name, getattr(self, name), ">= 0")
        check(0 < self.max_steering_deg < 90, "max_steering_deg", self.max_steering_deg, "0 < deg < 90")


@dataclass(frozen=True)
class EgoConfig:
    """One ego vehicle: where it enters, where it goes, its size and its plan follower."""

    entry: str = "south"  # approach it enters by (network-specific names), or "random"
    maneuver: Maneuver = "random"  # what it does at the junction; "random" picks one per episode
    spawn_s_m: tuple[float, float] = (45.0, 60.0)  # [m] range of start positions along the entry lane
    speed_mps: tuple[float, float] = (6.0, 9.0)  # [m/s] range of start speeds
    size_m: tuple[float, float, float] = (5.0, 2.0, 1.5)  # [m] length, width, height
    clear_radius_m: float = 20.0  # [m] traffic this close to the ego's start is removed at reset
    controller: ControllerConfig = field(default_factory=ControllerConfig)

    def __post_init__(self) -> None:
        check(_range_ok(self.spawn_s_m), "spawn_s_m", self.spawn_s_m, "0 <= min <= max")
        check(_range_ok(self.speed_mps), "speed_mps", self.speed_mps, "0 <= min <= max")
        check(all(v > 0 for v in self.size_m), "size_m", self.size_m, "positive sizes")
        check(self.clear_radius_m >= 0, "clear_radius_m", self.clear_radius_m, ">= 0")
