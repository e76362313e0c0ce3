"""The world's traffic (sim/traffic.py) drives by highway-env's physics.

``TrafficVehicle`` re-implements highway-env's IDM, lateral controller and bicycle model
in scalar ``math`` for speed, and ``WorldRoad`` finds the vehicle ahead from an index. These
tests hold them to highway-env's own code:

- frame by frame on a seeded intersection episode, from the same state: each vehicle's
  steering equals highway-env's ``ControlledVehicle.steering_control``, its acceleration
  equals ``IDMVehicle.acceleration`` (where the world's own rules do not cap it), its
  vehicle ahead on its lane is the one ``Road.neighbour_vehicles`` finds, and its next
  state equals highway-env's ``Vehicle.step`` with the same action;
- over 4 s, a road of highway-env's own ``IDMVehicle``s on highway-env's own ``Road``
  drives the same trajectories as the same vehicles as ``TrafficVehicle``s on a
  ``WorldRoad``.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from highway_env.road.road import Road
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle

from coopdrive.conventions import FRAME_DT_S, STANDING_MPS
from coopdrive.scenario import load_scenario
from coopdrive.sim.autopilot import RouteFollower
from coopdrive.sim.traffic import TrafficVehicle
from coopdrive.sim.world import World

# [rad, m/s^2, m, m/s] one frame from the same state: the same equations in math instead
# of numpy, so only rounding differs (measured: steering 1.2e-15, acceleration 1.3e-15,
# next position, heading and speed 0, bit for bit)
FRAME_TOL = 1e-9
# [m, rad, m/s] after 4 s (40 frames) of highway-env's road against ours: the frame's
# rounding, carried along (measured: 3.6e-15)
TRAJECTORY_TOL = 1e-9
TRAFFIC_ONLY = ["traffic.truck_share=0", "vrus.initial_pedestrians=0", "vrus.initial_cyclists=0",
                "vrus.pedestrian_rate_hz=0", "vrus.cyclist_rate_hz=0"]  # cars only, no one on foot or bike


def test_one_frame_equals_highway_env_idm_steering_and_bicycle():
    world = World(load_scenario("intersection-dense", TRAFFIC_ONLY))
    world.reset(4)
    road = world.road
    act, step = road.act, road.step
    counts = {"steering": 0, "leader": 0, "idm": 0, "idm_behind": 0, "state": 0, "frames": 0}
    compared = set()  # uids of the vehicles whose IDM was compared

    def checked_act():
        act()
        for v in road.vehicles:
            if not isinstance(v, TrafficVehicle) or v.crashed:
                continue  # egos follow the policy's plan; a crashed vehicle keeps no command
            assert v.half_wheelbase == v.LENGTH / 2  # cars: highway-env's half-length axle distance
            want = ControlledVehicle.steering_control(v, v.target_lane_index)
            assert abs(v.action["steering"] - want) <= FRAME_TOL
            counts["steering"] += 1
            # the indexed search for the vehicle ahead is highway-env's where both look
            # at the same lane; highway-env also counts anyone whose position lies on the
            # lane's strip, which in the junction takes in vehicles on crossing lanes (the
            # world leaves crossings to right of way), and the world also looks along the
            # lanes after this one
            front, _ = road.front_vehicle(v, v.lane_index)
            hw_front, _ = Road.neighbour_vehicles(road, v, v.lane_index)
            if any(f is not None and f.lane_index == v.lane_index for f in (front, hw_front)):
                assert hw_front is front
                counts["leader"] += 1
            # IDM itself; skipped where the command is capped by the world's own rules:
            # a finite stop gap (a crosswalk in use, right of way), a lane change (the
            # target lane's leader caps it too), a slow leader (keep clear of crosswalks
            # and the junction), or a leader on another lane (highway-env measures the gap
            # along the vehicle's own lane only; the world along the lanes after it)
            if (np.isfinite(v.stop_gap) or v.target_lane_index != v.lane_index
                    or (front is not None and (front.lane_index != v.lane_index or front.speed < STANDING_MPS))):
                continue
            twin = copy.copy(v)
            # highway-env drives toward target_speed within the lane's limit; the world
            # also slows for the bend ahead: give highway-env that speed
            twin.target_speed = v.free_speed()
            want = float(np.clip(IDMVehicle.acceleration(twin, twin, front), -v.ACC_MAX, v.ACC_MAX))
            assert v.action["acceleration"] == pytest.approx(want, abs=FRAME_TOL)
            counts["idm"] += 1
            counts["idm_behind"] += front is not None
            compared.add(v.uid)

    def checked_step(dt):
        refs = []
        for v in road.vehicles:
            # highway-env's own bicycle; its axle distance is LENGTH / 2, ours is capped
            # (MAX_HALF_WHEELBASE_M, for trucks): give it ours, which cars share with it
            ref = Vehicle(None, v.position.copy(), v.heading, v.speed)
            ref.LENGTH, ref.crashed = 2 * v.half_wheelbase, v.crashed
            action = dict(v.action)
            if isinstance(v, TrafficVehicle) and v.speed + action["acceleration"] * dt < 0.0:
                action["acceleration"] = -v.speed / dt  # the world's no-reverse clamp
            ref.act(action)
            ref.step(dt)
            refs.append(ref)
        step(dt)
        for v, ref in zip(road.vehicles, refs):
            np.testing.assert_allclose(v.position, ref.position, rtol=0, atol=FRAME_TOL)
            assert v.heading == pytest.approx(ref.heading, abs=FRAME_TOL)
            assert v.speed == pytest.approx(ref.speed, abs=FRAME_TOL)
            # the route-aware lane tracking keeps the position on the lane it reports
            s, lat = v.lane.local_coordinates(v.position)
            assert (v.lane_s, v.lane_lat) == pytest.approx((s, lat), abs=FRAME_TOL)
            counts["state"] += 1
        counts["frames"] += 1

    road.act, road.step = checked_act, checked_step
    follower = RouteFollower()
    snap = world.snapshot()
    for _ in range(10):  # 5 s, 50 frames
        snap = world.step([follower.plan(world, 0, snap)])
    # enough comparisons that the test cannot pass vacuously
    # (measured: 345 steering, 136 leader, 260 IDM of 8 vehicles, 133 of them behind a leader, 395 states)
    assert counts["frames"] == 50 and len(compared) >= 6
    assert counts["steering"] > 300 and counts["leader"] > 100 and counts["idm"] > 200 and counts["idm_behind"] > 100
    assert counts["state"] > 350


def test_trajectories_equal_highway_env_idm_vehicles_on_its_own_road():
    # a one-lane highway, cars only: nothing of the world's own rules binds (no crosswalks,
    # no right of way, no bends, no lane to change to, the ego parked 1 km off the road),
    # so what is compared is the physics the world shares with highway-env
    world = World(load_scenario("highway-ego", ["world.lanes=1", "traffic.truck_share=0",
                                                "traffic.initial_vehicles=14"]))
    world.reset(2)
    ego = world.egos[0]
    ego.position[1] = 1000.0
    ego.on_state_update()
    world.invalidate_kinematics()
    ref_road = Road(network=world.layout.network, vehicles=[], np_random=np.random.default_rng(0))
    for t in world.traffic:
        r = IDMVehicle(ref_road, t.position.copy(), t.heading, t.speed, target_lane_index=t.target_lane_index,
                       target_speed=t.target_speed, route=list(t.route), enable_lane_change=False, timer=t.timer)
        for name in ("LENGTH", "WIDTH", "DELTA", "DISTANCE_WANTED", "TIME_WANTED", "COMFORT_ACC_MAX",
                     "COMFORT_ACC_MIN"):
            setattr(r, name, getattr(t, name))  # the world's per-vehicle IDM parameters
        ref_road.vehicles.append(r)
    assert len(ref_road.vehicles) >= 10
    ours, theirs = [], []

    def record(_snap):
        ours.append([(*t.position, t.heading, t.speed) for t in world.traffic])
        ref_road.act()
        ref_road.step(FRAME_DT_S)
        theirs.append([(*r.position, r.heading, r.speed) for r in ref_road.vehicles])

    for _ in range(8):  # 4 s, 40 frames
        world.step(controls=[(0.0, 0.0)], on_frame=record)
    ours, theirs = np.array(ours), np.array(theirs)
    assert ours.shape == theirs.shape == (40, len(ref_road.vehicles), 4)
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=TRAJECTORY_TOL)
    assert np.ptp(ours[:, :, 3]) > 1.0  # [m/s] it is not a trivial cruise: speeds change
