"""The privileged expert: stops for people on its path, yields to hidden crossing
traffic, and serves as the environment's ``expert=``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from coopdrive.environment.parallel import CoopDriveEnv
from coopdrive.policies.ego import Expert, ExpertParams, IdmCamera
from coopdrive.policies.registry import make_agent
from coopdrive.scenario import ScenarioConfig
from coopdrive.sim.config import EgoConfig, OccluderConfig, TrafficConfig, VruConfig, WorldConfig
from coopdrive.sim.world import World

QUIET_TRAFFIC = TrafficConfig(initial_vehicles=0, spawn_probability=0.0, warmup_s=0.0)
NO_PEOPLE = VruConfig(initial_pedestrians=0, initial_cyclists=0, pedestrian_rate_hz=0.0, cyclist_rate_hz=0.0)
CORNER_BUILDINGS = (OccluderConfig(kind="building", center=(35.0, 35.0), size=(50.0, 50.0), height_m=15.0,
                                   mirror="corners"),)


def _midblock() -> ScenarioConfig:
    return ScenarioConfig(world=WorldConfig(network="midblock", speed_limit_mps=12.0, road_length_m=300.0),
                          traffic=QUIET_TRAFFIC, vrus=NO_PEOPLE,
                          egos=(EgoConfig(entry="west", maneuver="straight", spawn_s_m=(100.0, 100.0),
                                          speed_mps=(10.0, 10.0)),))


def _standing_pedestrian(world: World) -> int:
    """Put a pedestrian standing still on the crosswalk, right on the ego's route."""
    route = world.route(0)
    cw = int(world.route_crosswalks(route)[0, 0])
    vr = world.vrus
    tpl = next(k for k, t in enumerate(vr.templates) if t.crosswalk == cw)
    s = np.linspace(0.0, vr.tpl_len[tpl], 128)
    lateral = [abs(route.project(p)[1]) for p in vr.tpl_points[tpl]]
    return world.add_vru(tpl, float(s[int(np.argmin(lateral))]), speed_mps=0.0)


@pytest.mark.parametrize("rule_hints", [True, False])
def test_expert_stops_for_a_pedestrian_standing_on_its_path(rule_hints):
    world = World(_midblock())
    snap = world.reset(3)
    uid = _standing_pedestrian(world)
    snap = world.snapshot()
    expert = Expert(dataclasses.replace(ExpertParams(), rule_hints=rule_hints))
    for _ in range(30):  # 15 s: enough to reach the crosswalk at 10 m/s many times over
        snap = world.step([expert.plan_world(world, 0, snap)])
    status = world.ego_status(0)
    ped = snap.position[list(snap.ids).index(uid)]
    gap = np.hypot(*(ped - snap.position[0]))
    assert not status.crashed
    assert snap.speed[0] < 0.5  # standing
    assert 2.5 < gap < 12.0  # in front of the pedestrian, not far short of it


def test_expert_yields_to_a_hidden_crossing_car_the_camera_ignores():
    sc = ScenarioConfig(world=WorldConfig(network="intersection"), traffic=QUIET_TRAFFIC, vrus=NO_PEOPLE,
                        occluders=CORNER_BUILDINGS,
                        egos=(EgoConfig(entry="south", maneuver="straight", spawn_s_m=(55.0, 55.0),
                                        speed_mps=(9.0, 9.0)),))
    env = CoopDriveEnv(sc)
    obs, _ = env.reset(seed=0)
    world = env.world
    # a car on the priority road from the west, timed to meet the ego in the junction
    car = world.add_traffic(world.layout.entries["west"], "straight", 58.0, 10.0)
    obs, *_ = env.step({"ego_0": np.tile([4.5, 0.0], (6, 1)), "rsu_0": np.zeros(32)} if "rsu_0" in env.agents
                       else {"ego_0": np.tile([4.5, 0.0], (6, 1))})
    camera_ctx = env.ego_context("ego_0")
    assert car.uid not in set(camera_ctx.visible.ids.tolist())  # hidden behind the corner building
    expert, camera = Expert(), IdmCamera(make_agent("idm-camera").params)
    plan_expert = expert.plan(obs["ego_0"], env.ego_context("ego_0", privileged=True))
    plan_camera = camera.plan(obs["ego_0"], camera_ctx)
    assert camera.last.name == "cruise@1"  # nothing in sight: full speed
    assert expert.last.name != "cruise@1"
    assert plan_camera[:, 0].sum() > plan_expert[:, 0].sum() + 2.0  # [m] the expert slows for the car


def test_expert_is_the_envs_expert_and_plans_in_the_action_space():
    env = CoopDriveEnv("intersection-occluded", expert=Expert().env_expert())
    _, infos = env.reset(seed=1)
    plan = infos["ego_0"]["expert_plan"]
    assert plan.shape == (6, 2) and plan.dtype == np.float32
    space = env.action_space("ego_0")
    assert space.contains(plan)


def _hint_world(junction_roads=(), decisions=frozenset(), egos=()):
    from types import SimpleNamespace

    return SimpleNamespace(layout=SimpleNamespace(junction_roads=set(junction_roads)),
                           right_of_way_decisions=decisions, egos=list(egos))


def _ego(uid=0, road=("o0", "ir0"), stop_gap=np.inf, crosswalk_gap=np.inf, yield_gap=np.inf):
    from types import SimpleNamespace

    return SimpleNamespace(uid=uid, lane_index=(*road, 0), stop_gap=min(stop_gap, crosswalk_gap, yield_gap),
                           crosswalk_gap=crosswalk_gap, yield_gap=yield_gap)


def test_expert_leaves_the_exit_crosswalk_to_its_own_predictions():
    junctions = np.array([[10.0, 30.0]])  # the junction 10..30 m ahead of the ego's centre
    entry = _ego(crosswalk_gap=3.0)  # people on the crosswalk before the junction: stop there
    assert Expert._hint(_hint_world(), entry, junctions, 5.0) == 3.0
    exit_ = _ego(crosswalk_gap=30.0, yield_gap=12.0)  # people on the one after it: the yield point remains
    assert Expert._hint(_hint_world(), exit_, junctions, 5.0) == 12.0
    assert Expert._hint(_hint_world(), _ego(crosswalk_gap=30.0), junctions, 5.0) == np.inf


def test_expert_in_the_junction_gives_way_only_to_another_ego():
    inside = ("ir0", "il2")
    me, other = _ego(uid=0, road=inside, yield_gap=4.0), _ego(uid=1)
    junctions = np.array([[-5.0, 15.0]])
    to_traffic = _hint_world([inside], frozenset({(0, 7)}), [me, other])  # uid 7: background traffic
    assert Expert._hint(to_traffic, me, junctions, 5.0) == np.inf  # clear the junction
    to_ego = _hint_world([inside], frozenset({(0, 1)}), [me, other])
    assert Expert._hint(to_ego, me, junctions, 5.0) == 4.0  # the rules made it the one that waits


def test_expert_predicts_released_traffic_to_move_off():
    sc = ScenarioConfig(world=WorldConfig(network="intersection"), traffic=QUIET_TRAFFIC, vrus=NO_PEOPLE,
                        egos=(EgoConfig(entry="south", maneuver="straight", spawn_s_m=(30.0, 30.0),
                                        speed_mps=(0.0, 0.0)),))
    world = World(sc)
    world.reset(0)
    car = world.add_traffic(world.layout.entries["west"], "straight", 80.0, 0.0)
    snap = world.snapshot()
    row = snap.ego_rows[0]
    expert = Expert()
    moves = lambda ob: float(np.hypot(*(ob.future[0, -1] - ob.position[0])))  # noqa: E731
    car.stop_gap = np.inf  # nothing holds it: it pulls away from standing
    ob = expert.predict(world, snap, row, snap.position[row], float(snap.heading[row]))
    assert moves(ob) > 10.0  # [m] in the 5 s horizon
    car.stop_gap = 2.0  # held at its yield point
    ob = expert.predict(world, snap, row, snap.position[row], float(snap.heading[row]))
    assert moves(ob) < 2.5


def _expert_world(speed_limit: float = 10.0) -> World:
    sc = ScenarioConfig(world=WorldConfig(network="intersection", speed_limit_mps=speed_limit), traffic=QUIET_TRAFFIC,
                        vrus=NO_PEOPLE, egos=(EgoConfig(entry="south", maneuver="straight", spawn_s_m=(30.0, 30.0),
                                                        speed_mps=(0.0, 0.0)),))
    world = World(sc)
    world.reset(0)
    return world


def test_expert_predicts_a_standing_vehicle_where_and_as_it_stands():
    # a truck that stopped mid-turn stands yawed off its lane's tangent: the prediction keeps
    # its pose (a box rotated to the tangent would miss its corners by up to a metre)
    world = _expert_world()
    truck = world.add_traffic(world.layout.entries["east"], "left", 104.0, 0.0, truck=True)
    truck.heading += 0.2
    truck.stop_gap = 0.0
    snap = world.snapshot()
    row = snap.ego_rows[0]
    ob = Expert().predict(world, snap, row, snap.position[row], float(snap.heading[row]))
    k = int(np.flatnonzero(~ob.vulnerable)[0])
    np.testing.assert_allclose(ob.future[k], np.repeat(ob.position[k][None], len(ob.future[k]), 0), atol=1e-9)
    np.testing.assert_allclose(ob.future_heading[k], ob.heading[k], atol=1e-9)


def test_expert_predicts_traffic_to_slow_down_for_its_turn():
    travel = {}
    for maneuver in ("straight", "right"):
        world = _expert_world(speed_limit=14.0)
        car = world.add_traffic(world.layout.entries["west"], maneuver, 90.0, 14.0)
        car.target_speed = 14.0
        snap = world.snapshot()
        row = snap.ego_rows[0]
        ob = Expert().predict(world, snap, row, snap.position[row], float(snap.heading[row]))
        k = int(np.flatnonzero(~ob.vulnerable)[0])  # the car: the only other road user
        travel[maneuver] = float(np.sum(np.hypot(*np.diff(ob.future[k], axis=0).T)))
    assert travel["straight"] > 0.95 * 14.0 * (5.0 - 0.25)  # at its speed
    assert travel["right"] < 0.8 * travel["straight"]  # slowed to ~5 m/s in the 9 m turn
