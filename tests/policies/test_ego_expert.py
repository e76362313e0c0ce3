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
