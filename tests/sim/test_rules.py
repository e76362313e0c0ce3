"""World rules in constructed scenes: right-of-way stop points keep crosswalks clear,
traffic brakes as hard as it must for a vehicle standing in its way, a vehicle past its
stop point clears the junction, and pedestrians do not walk into a standing car."""

from __future__ import annotations

import numpy as np

from coopdrive.sim import rules
from coopdrive.sim.frames import hw_to_world_heading, hw_to_world_xy
from coopdrive.sim.shapes import box_corners, convex_overlap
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
        if np.isfinite(car.yield_stop_s):
            stops.append(car.yield_stop_s)
        if car.speed < rules.STOPPED_MPS:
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
    world._stop_gaps()
    assert not np.isfinite(car.stop_gap), "parked in the crossing path"
    car.stop_hard = True  # but never past someone standing in its way
    world._stop_gaps()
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
