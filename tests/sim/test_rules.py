"""World rules in constructed scenes: right-of-way stop points keep crosswalks clear,
traffic brakes as hard as it must for a vehicle standing in its way, a vehicle past its
stop point clears the junction, and pedestrians do not walk into a standing car."""

from __future__ import annotations

import numpy as np

from coopdrive.conventions import STANDING_MPS
from coopdrive.sim import rules
from coopdrive.sim.frames import hw_to_world_heading, hw_to_world_xy
from coopdrive.geometry import box_corners, convex_overlap
from coopdrive.sim.world import World

from sim_helpers import quiet


def _alone():
    world = World(quiet())
    world.reset(0)
    world.egos[0].position[1] = -1000.0  # park the ego far away, out of the scene
    world.egos[0].on_state_update()
    return world


def _box(v) -> np.ndarray:
    return box_corners(hw_to_world_xy(v.position[None])[0], float(hw_to_world_heading(np.array([v.heading]))[0]),
                       v.LENGTH, v.WIDTH)


def test_yield_stop_point_lies_before_the_crosswalk():
    world = _alone()
    # a south car (minor road) yields to an east car (priority) turning left into the
    # south arm: its stop point at the junction edge would leave it on the crosswalk
    car = world.add_traffic(("o0", "ir0", 0), "straight", s_m=60.0, speed_mps=8.0)
    world.add_traffic(("o3", "ir3", 0), "left", s_m=80.0, speed_mps=8.0)
    line = world.route_crosswalks(car.itinerary)[0, 1] - rules.CROSSWALK_MARGIN_M  # before the south crosswalk
    cw = world.layout.crosswalks[0]
    stops = []
    for _ in range(16):
        world.step(controls=[(0.0, 0.0)])
        # stop points given while its bumper is still short of the line (the east car slows
        # in its turn, and later checks may flag the conflict again once it rolls past)
        if np.isfinite(car.yield_stop_s) and car.route_progress + car.LENGTH / 2 <= line:
            stops.append(car.yield_stop_s)
        if car.speed < STANDING_MPS:
            assert not convex_overlap(_box(car), cw.polygon[None])[0], "the yielding car waits on the crosswalk"
    assert stops and all(s <= line + 1e-9 for s in stops)
    assert car.route_progress > line  # and it went on once the way was clear


def _ego_standing_at(world, lane_index, s_m: float):
    """Put the ego on ``lane_index`` at ``s_m`` [m], standing (it is held with zero
    controls, and a standing vehicle does not roll)."""
    ego, lane = world.egos[0], world.layout.lane(lane_index)
    ego.position[:] = lane.position(s_m, 0.0)
    ego.heading = lane.heading_at(s_m)
    ego.speed = 0.0
    ego.on_state_update()
    return ego


def test_priority_car_brakes_hard_for_a_car_standing_in_the_junction():
    world = _alone()
    # the ego stands in the middle of the junction (south to north), and a priority car
    # comes from the east at 9 m/s, too close to stop at IDM's comfortable deceleration
    ego = _ego_standing_at(world, ("ir0", "il2", 0), 10.0)
    fast = world.add_traffic(("o3", "ir3", 0), "straight", s_m=80.0, speed_mps=9.0)
    hard = False
    for _ in range(10):
        world.step(controls=[(0.0, 0.0)])
        hard |= fast.stop_hard
        assert not fast.crashed and not ego.crashed, "the priority car drove into the standing one"
    assert hard and fast.speed < 0.5


def test_a_slow_car_past_its_stop_point_clears_the_junction():
    world = _alone()
    car = world.add_traffic(("o0", "ir0", 0), "straight", s_m=80.0, speed_mps=0.5)
    car.yield_stop_s = car.route_progress - 3.0  # its stop point lies behind it
    world.regulation.stop_gaps()
    assert not np.isfinite(car.stop_gap), "parked in the crossing path"
    car.stop_hard = True  # but never past someone standing in its way
    world.regulation.stop_gaps()
    assert car.stop_gap == 0.0


def test_pedestrian_waits_for_a_car_standing_across_its_crosswalk():
    world = _alone()
    ego = _ego_standing_at(world, ("o0", "ir0", 0), 96.0)  # across the south crosswalk
    cw = world.layout.crosswalks[0]
    assert convex_overlap(_box(ego), cw.polygon[None])[0]
    for tpl in (i for i, p in enumerate(world.vrus.templates) if p.crosswalk == 0):
        world.add_vru(tpl, world.vrus.tpl_kerb[tpl] + 0.1)  # just stepped off the kerb, walking at 1.3 m/s
    for _ in range(20):  # 10 s: long enough to cross the 8 m road twice over
        world.step(controls=[(0.0, 0.0)])
        assert not ego.crashed, "a pedestrian walked into the standing car"
    # the ones whose way the car blocks still wait on the crosswalk
    assert (world.vrus.phase == 2).any()
    ego.position[1] -= 30.0  # the car moves out of the way (teleported) and they go on
    ego.on_state_update()
    s0 = world.vrus.s.copy()
    world.step(controls=[(0.0, 0.0)])
    assert (world.vrus.s[world.vrus.phase == 2] > s0[world.vrus.phase == 2]).all()


def _max_offset_in_left_turn(world) -> float:
    truck = world.add_traffic(("o3", "ir3", 0), "left", s_m=80.0, speed_mps=8.0, truck=True)
    worst = 0.0
    for _ in range(16):
        world.step(controls=[(0.0, 0.0)])
        if truck.lane_index[:2] in world.layout.junction_roads:
            worst = max(worst, abs(truck.lane_lat))
    assert truck.route_k >= 2, "the truck did not get through its turn"
    return worst


def test_a_truck_turns_inside_its_lane(monkeypatch):
    from coopdrive.sim import traffic

    assert _max_offset_in_left_turn(_alone()) < 1.0  # [m] off its lane centre at worst
    # with highway-env's half-length axle distance (5 m for a 10 m truck) it swept wide
    monkeypatch.setattr(traffic, "MAX_HALF_WHEELBASE_M", 100.0)
    assert _max_offset_in_left_turn(_alone()) > 1.2


def test_a_wreck_stops_where_it_crashed():
    world = _alone()
    a = world.add_traffic(("o0", "ir0", 0), "straight", s_m=90.0, speed_mps=9.0)
    b = world.add_traffic(("o3", "ir3", 0), "straight", s_m=92.0, speed_mps=9.0)
    for v in (a, b):  # both ignore the rules: they meet in the junction
        v.stop_gap = np.inf
    reg = world.regulation
    reg.right_of_way = reg.stop_gaps = reg.watch_egos = lambda: None  # the rules off, on this world only
    for _ in range(8):
        world.step(controls=[(0.0, 0.0)])
        if a.crashed:
            break
    del reg.right_of_way, reg.stop_gaps, reg.watch_egos  # and on again
    assert a.crashed and b.crashed
    assert a.speed == 0.0 and b.speed == 0.0  # not coasting on, steering at zero, into a third
    where = a.position.copy()
    world.step(controls=[(0.0, 0.0)])
    assert np.allclose(a.position, where)


def test_traffic_does_not_queue_onto_the_crosswalk_behind_a_slow_leader():
    world = _alone()
    # the ego stands just inside the junction, south to north; a car follows it from behind
    _ego_standing_at(world, ("ir0", "il2", 0), 3.0)
    car = world.add_traffic(("o0", "ir0", 0), "straight", s_m=70.0, speed_mps=8.0)
    entry = world.route_crosswalks(car.itinerary)[0, 1]
    for _ in range(16):
        world.step(controls=[(0.0, 0.0)])
    front = car.route_progress + car.LENGTH / 2
    assert car.speed < 0.1 and front <= entry - rules.CROSSWALK_MARGIN_M + 0.3, \
        "the follower stands on the crosswalk behind the car in the junction"
    assert front > entry - 8.0  # it did come up to the line


def test_distance_to_standing_finds_the_box_in_the_way():
    world = _alone()
    car = world.add_traffic(("o0", "ir0", 0), "straight", s_m=60.0, speed_mps=8.0)
    ahead, h = car.itinerary.pose_at(np.array([car.route_progress + 15.0]))
    box = box_corners(ahead, h, np.array([5.0]), np.array([2.0]))
    gap = rules.distance_to_standing(car.itinerary, car.route_progress, 8.0, car.LENGTH, car.WIDTH, box)
    # centres 15 m apart, two 5 m cars, BLOCK_MARGIN_M: the front bumper can move ~10 - margin
    expect = 10.0 - rules.BLOCK_MARGIN_M
    assert expect - 0.6 <= gap <= expect
    for off, seen in ((6.0, False), (2.0 + 0.3, True)):  # centres this far apart sideways
        side = box_corners(ahead + np.array([[off, 0.0]]), h, np.array([5.0]), np.array([2.0]))
        got = rules.distance_to_standing(car.itinerary, car.route_progress, 8.0, car.LENGTH, car.WIDTH, side)
        assert np.isfinite(got) == seen  # 0.3 m beside its box: within WATCH_SIDE_M, it stops
    # beyond braking distance + margin at 2 m/s it is not looked at yet
    assert rules.distance_to_standing(car.itinerary, car.route_progress, 2.0, car.LENGTH, car.WIDTH, box) == np.inf


def test_traffic_watches_an_ego_that_stops_between_two_right_of_way_checks():
    world = _alone()
    world.step(controls=[(0.0, 0.0)])
    car = world.add_traffic(("o3", "ir3", 0), "straight", s_m=96.0, speed_mps=9.0)  # ~10 m from the ego box
    _ego_standing_at(world, ("ir0", "il2", 0), 10.0)  # appears in the junction, in the car's way
    world.invalidate_kinematics()
    world.regulation.stop_gaps()
    assert not car.stop_hard  # the rules have not looked since
    world.regulation.watch_egos()
    assert car.stop_hard and np.isfinite(car.stop_gap)


def test_traffic_does_not_move_off_into_an_ego_crossing_in_front_of_it():
    world = _alone()
    world.step(controls=[(0.0, 0.0)])
    car = world.add_traffic(world.layout.entries["west"], "straight", s_m=90.0, speed_mps=0.0)
    lane = world.layout.lane(("ir1", "il3", 0))  # standing in the junction, west to east
    car.position[:] = lane.position(6.0, 0.0)
    car.heading = lane.heading_at(6.0)
    car.on_state_update()
    ego = _ego_standing_at(world, ("ir0", "il2", 0), 10.0)  # crossing 2.5 m in front of it ...
    ego.speed = 4.0  # ... at speed: not "standing", but right in front of it
    world.invalidate_kinematics()
    world.regulation.stop_gaps()
    world.regulation.watch_egos()
    assert car.stop_hard and car.stop_gap < 10.0


def test_traffic_following_an_ego_is_left_to_idm():
    world = _alone()
    world.step(controls=[(0.0, 0.0)])
    ego = _ego_standing_at(world, ("o0", "ir0", 0), 70.0)
    ego.speed = 8.0  # driving ahead of the car on its lane
    car = world.add_traffic(("o0", "ir0", 0), "straight", s_m=60.0, speed_mps=8.0)
    world.invalidate_kinematics()
    world.regulation.stop_gaps()
    world.regulation.watch_egos()
    assert not car.stop_hard
