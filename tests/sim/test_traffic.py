"""Background traffic: it yields to people on crosswalks, and worlds do not leak into
each other (highway-env's intersection env mutates IDMVehicle's class attributes)."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import highway_env  # noqa: F401 - registers highway-env's envs
import numpy as np
import pytest
from highway_env.vehicle.behavior import IDMVehicle

from coopdrive.sim import routes
from coopdrive.sim.autopilot import RouteFollower
from coopdrive.sim.config import TrafficConfig
from coopdrive.geometry import box_corners, convex_overlap
from coopdrive.sim.world import World

from sim_helpers import drive, quiet


def _same(a, b) -> bool:
    return all(np.array_equal(getattr(x, f), getattr(y, f)) for x, y in zip(a, b)
               for f in ("ids", "position", "heading", "velocity", "length"))


def test_traffic_stops_for_a_pedestrian_on_the_crosswalk():
    world = World(quiet())
    world.reset(0)
    world.egos[0].position[1] = -1000.0  # park the ego far away, out of the scene
    car = world.add_traffic(("o0", "ir0", 0), "straight", s_m=40.0, speed_mps=9.0)
    cw = world.layout.crosswalks[0]  # across the south arm, the car's way in
    tpl = next(i for i, p in enumerate(world.vrus.templates) if p.crosswalk == 0)
    world.add_vru(tpl, world.vrus.tpl_kerb[tpl] + 3.0, speed_mps=0.25)  # slowly crossing
    for _ in range(16):  # 8 s: the pedestrian is still on the crosswalk
        world.step(controls=[(0.0, 0.0)])
        box = box_corners(car.position * [1, -1], -car.heading, car.LENGTH, car.WIDTH)
        assert not convex_overlap(box, cw.polygon[None])[0], "the car drove onto an occupied crosswalk"
    entry_s = world.route_crosswalks(car.itinerary)[0, 1]  # route arc length where the crosswalk begins
    assert car.speed < 1.5 and entry_s - 8.0 < car.route_progress + car.LENGTH / 2 < entry_s  # waiting at it
    world.vrus.s[:] = world.vrus.s_end  # the pedestrian has gone
    for _ in range(8):
        world.step(controls=[(0.0, 0.0)])
    assert car.route_progress > 100.0  # and then it drives on


@pytest.mark.parametrize("maneuver, radius_m", [("right", 9.0), ("left", 13.0), ("straight", np.inf)])
def test_traffic_slows_for_the_turns_and_keeps_the_limit_on_straights(maneuver, radius_m):
    world = World(quiet(world=dataclasses.replace(quiet().world, speed_limit_mps=14.0)))
    world.reset(0)
    world.egos[0].position[1] = -1000.0  # park the ego far away, out of the scene
    car = world.add_traffic(("o0", "ir0", 0), maneuver, s_m=20.0, speed_mps=14.0)
    car.target_speed = 14.0
    in_junction, speeds = [], []
    for _ in range(24):
        world.step(controls=[(0.0, 0.0)])
        speeds.append(car.speed)
        if car.lane_index[:2] in world.layout.junction_roads:
            in_junction.append(car.speed)
    assert in_junction, "the car never reached the junction"
    if np.isfinite(radius_m):  # the turn at about sqrt(a_lat R): 5.2 / 6.2 m/s, not the 14 m/s limit
        bend = np.sqrt(routes.TURN_LAT_ACCEL * radius_m)
        assert max(in_junction) ** 2 / radius_m < 4.89  # NAVSIM's comfort bound on |a_lat| (IDM lags a little)
        assert min(in_junction) > 0.8 * bend
    else:
        assert min(in_junction) > 13.0
    assert max(speeds) > 13.0  # the limit on the approach and after the turn


@pytest.mark.parametrize("maneuver", ["left", "right", "straight"])
def test_traffic_takes_the_lane_of_its_route_where_lanes_fork(maneuver):
    # the three lanes out of a junction entry start at one point; the closest by heading
    # is the straight one, on which a turning car's route progress stood still (its rules
    # then planned from a stale position and it drove into an ego standing in its turn)
    world = World(quiet())
    world.reset(0)
    world.egos[0].position[1] = -1000.0
    car = world.add_traffic(("o3", "ir3", 0), maneuver, s_m=90.0, speed_mps=3.0)  # (left at 3 m/s: it did)
    junction_road = car.itinerary.roads[1]
    progress = []
    for _ in range(16):
        world.step(controls=[(0.0, 0.0)])
        progress.append(car.route_progress)
        if car.lane_index[:2] in world.layout.junction_roads:
            assert car.lane_index[:2] == junction_road
    assert car.itinerary.roads.index(car.lane_index[:2]) >= 1  # it got there
    assert np.all(np.diff(progress) > 0.5)  # [m] per 0.5 s step: never frozen


@pytest.mark.filterwarnings("ignore:.*intersection-v0 is out of date")
def test_two_worlds_with_different_settings_are_independent():
    timid = dataclasses.replace(quiet().traffic, initial_vehicles=10, spawn_probability=0.6, warmup_s=1.0,
                                distance_wanted_m=25.0, comfort_acc_max=1.0)
    brisk = dataclasses.replace(timid, distance_wanted_m=7.0, comfort_acc_max=6.0)
    alone = drive(World(quiet(traffic=brisk)), 5, 12)
    # highway-env's own intersection env assigns IDMVehicle.DISTANCE_WANTED & co on the class
    saved = {n: getattr(IDMVehicle, n) for n in ("DISTANCE_WANTED", "COMFORT_ACC_MAX", "COMFORT_ACC_MIN")}
    env = gym.make("intersection-v0")
    env.reset(seed=0)
    env.close()
    assert IDMVehicle.DISTANCE_WANTED == 7  # the leak this test is about
    a, b = World(quiet(traffic=brisk)), World(quiet(traffic=timid))
    ap = RouteFollower()
    sa, sb = [a.reset(5)], [b.reset(5)]
    for _ in range(12):  # interleaved, in one process, after highway-env touched the class
        sa.append(a.step([ap.plan(a, 0, sa[-1])]))
        sb.append(b.step([ap.plan(b, 0, sb[-1])]))
    assert _same(alone, sa)
    assert not _same(sa, sb)
    assert all(v.DISTANCE_WANTED == 25.0 for v in b.traffic) and all(v.DISTANCE_WANTED == 7.0 for v in a.traffic)
    for name, value in saved.items():  # undo highway-env's leak for the tests that follow
        setattr(IDMVehicle, name, value)


def test_world_never_mutates_highway_env_classes():
    names = [n for n in vars(IDMVehicle) if n.isupper()]
    before = {n: getattr(IDMVehicle, n) for n in names}
    world = World(quiet(traffic=TrafficConfig(initial_vehicles=8, spawn_probability=0.6, distance_wanted_m=30.0,
                                              comfort_acc_max=1.5, comfort_acc_min=-1.0, politeness=0.7)))
    drive(world, 2, 6)
    assert {n: getattr(IDMVehicle, n) for n in names} == before
