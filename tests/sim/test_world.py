"""The world's outputs: deterministic snapshots, navigation commands from the route,
lane geometry for MAP, the camera's ground map, and the debug render."""

from __future__ import annotations

import numpy as np
import pytest

from coopdrive.sim.truth import GroundMap
from coopdrive.sim.config import EgoConfig
from coopdrive.sim.render import Overlays
from coopdrive.sim.routes import NavCommand
from coopdrive.sim.truth import ObjectClass
from coopdrive.sim.world import World

from sim_helpers import drive, quiet

FIELDS = ("time_s", "ids", "classes", "position", "heading", "velocity", "length", "width", "height", "ego_rows")


def _identical(a, b) -> bool:
    return len(a) == len(b) and all(
        np.array_equal(np.asarray(getattr(x, f)), np.asarray(getattr(y, f))) for x, y in zip(a, b) for f in FIELDS)


def test_same_seed_same_episode_bit_for_bit(occluded):
    first = drive(World(occluded), 11, 16)
    again = drive(World(occluded), 11, 16)
    world = World(occluded)
    drive(world, 3, 16)
    reused = drive(world, 11, 16)  # a world reset again gives the same episode too
    assert _identical(first, again) and _identical(first, reused)
    assert not _identical(first, drive(World(occluded), 12, 16))


def test_snapshot_contract(occluded):
    snaps = drive(World(occluded), 2, 10)
    seen: dict[int, int] = {}
    for s in snaps:
        n = len(s)
        assert s.ids.dtype == np.int64 and s.classes.dtype == np.int8 and s.position.shape == (n, 2)
        assert s.velocity.shape == (n, 2) and s.heading.shape == s.length.shape == s.width.shape == s.height.shape == (n,)
        assert len(set(s.ids.tolist())) == n and s.ego_rows == (0,)
        assert s.classes[0] == ObjectClass.VEHICLE
        for uid, cls in zip(s.ids.tolist(), s.classes.tolist()):
            assert seen.setdefault(uid, cls) == cls  # ids are stable: one road user, one class
    assert np.isclose(snaps[-1].time_s, 5.0)
    assert {ObjectClass.VEHICLE, ObjectClass.PEDESTRIAN} <= set(np.concatenate([s.classes for s in snaps]).tolist())


@pytest.mark.parametrize("maneuver, command", [("left", NavCommand.LEFT), ("straight", NavCommand.STRAIGHT),
                                               ("right", NavCommand.RIGHT)])
def test_nav_command_comes_from_the_route(maneuver, command):
    far = EgoConfig(entry="south", maneuver=maneuver, spawn_s_m=(5.0, 5.0), speed_mps=(8.0, 8.0))
    world = World(quiet(egos=(far,)))
    world.reset(0)
    assert world.nav_command(0) == NavCommand.STRAIGHT  # the junction is 95 m ahead: nothing to announce yet
    world.egos[0].position[1] = 111.0 - 50.0  # 50 m along the south arm (highway-env frame: y down)
    world.egos[0].on_state_update()
    wrong_way = np.array([[4.0, -0.8 * k] for k in range(1, 7)])  # a plan veering right, whatever the route
    world.step([wrong_way])
    assert world.nav_command(0) == command  # the route decides, not the plan
    assert world.ego_status(0).route_length_m == world.route(0).length


def test_lane_map_for_map_messages():
    world = World(quiet())
    lanes = world.lane_map.lanes
    ids = [lane.lane_id for lane in lanes]
    assert len(set(ids)) == len(ids) and min(ids) >= 1 and max(ids) <= 255
    ingress = world.lane_map.by_key(("o0", "ir0", 0))
    assert ingress.ingress_approach == 1 and ingress.egress_approach == 0 and ingress.width_m == 4.0
    assert sorted(m for _, m in ingress.connects_to) == ["left", "right", "straight"]
    targets = {world.lane_map.lanes[i - 1].key for i, _ in ingress.connects_to}
    assert targets == {("il1", "o1", 0), ("il2", "o2", 0), ("il3", "o3", 0)}
    assert np.allclose(ingress.centreline[[0, -1]], [[2.0, -111.0], [2.0, -11.0]])  # world frame, travel order
    assert sum(lane.kind == "crosswalk" for lane in lanes) == 4


def test_ground_map_and_render(occluded):
    world = World(occluded)
    assert isinstance(world.ground_map, GroundMap)
    assert len(world.ground_map.road_polygons) == 20 and len(world.ground_map.crosswalks) == 4
    world.reset(1)
    img = world.render(size_px=200)
    assert img.shape == (200, 200, 3) and img.dtype == np.uint8
    ov = Overlays(seen={"ego_0": world.snapshot().ids[:3]}, tracks=[world.snapshot().corners()[:2]],
                  messages=[(np.array([-7.5, -7.5]), world.egos[0].world_xy)],
                  plans={0: world.egos[0].world_xy + np.arange(1, 7)[:, None] * np.array([0.0, 4.0])})
    with_overlays = world.render(overlays=ov, size_px=200)
    assert with_overlays.shape == img.shape and not np.array_equal(with_overlays, img)


def test_step_checks_its_inputs():
    world = World(quiet())
    with pytest.raises(RuntimeError, match="reset"):
        world.step()
    world.reset(0)
    with pytest.raises(ValueError, match="2 plans for 1 egos"):
        world.step([np.zeros((6, 2)), np.zeros((6, 2))])
    with pytest.raises(KeyError, match="ego_7"):
        world.step({"ego_7": np.zeros((6, 2))})
    world.step({"ego_0": np.tile([4.0, 0.0], (6, 1))})
