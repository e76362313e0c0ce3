"""The environment passes the ecosystem's own checks on every scenario preset:
PettingZoo's parallel and seed tests, the AEC API test on the converted env, TorchRL's
PettingZooWrapper spec check, and Gymnasium's env checker on the single-ego view."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

import coopdrive
from coopdrive.scenario import scenario_names

SHORT = ("world.duration_s=6",)  # full episodes, kept short for the default test run


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pettingzoo's advisory warnings about Dict spaces
        yield


@pytest.mark.parametrize("scenario", scenario_names())
def test_pettingzoo_parallel_and_seed_tests(scenario):
    parallel_api_test(coopdrive.parallel_env(scenario, overrides=SHORT), num_cycles=15)
    parallel_seed_test(lambda: coopdrive.parallel_env(scenario, overrides=SHORT), num_cycles=15)


@pytest.mark.parametrize("scenario", ["intersection-occluded", "multi-cav-intersection", "highway-ego"])
def test_aec_api_test_on_the_converted_env(scenario):
    api_test(coopdrive.env(scenario, overrides=SHORT), num_cycles=15)


@pytest.mark.parametrize("scenario", ["intersection-occluded", "multi-cav-intersection"])
def test_torchrl_wrapper_specs(scenario):
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    env = PettingZooWrapper(coopdrive.parallel_env(scenario, overrides=SHORT), use_mask=True)
    assert set(env.group_map) == {"ego", "rsu"}
    check_env_specs(env)
    td = env.rollout(3)
    assert td["ego", "observation", "camera"].shape[-4:] == (2, 3, 64, 192)
    assert td["rsu", "action"].shape[-1] == 32


def test_gymnasium_single_ego_env_passes_check_env():
    from gymnasium.utils.env_checker import check_env

    check_env(coopdrive.gym_env("intersection-occluded", rsu="risk", overrides=SHORT), skip_render_check=True)
    made = gymnasium.make(coopdrive.GYM_ID, scenario="midblock-crossing", rsu="all", overrides=SHORT)
    obs, _ = made.reset(seed=0)
    assert made.observation_space.contains(obs)


def test_spaces_are_fixed_and_cached():
    env = coopdrive.parallel_env("multi-cav-intersection", overrides=SHORT)
    assert env.possible_agents[: len(env.ego_names)] == list(env.ego_names)
    assert all(a.startswith(("ego_", "rsu_")) for a in env.possible_agents)
    for agent in env.possible_agents:
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
    ego = env.observation_space("ego_0")
    assert "speed" not in ego.spaces  # excluded by default: the kinematic shortcut
    assert ego["v2x"].shape == (16, 13) and ego["camera"].shape == (2, 3, 64, 192)
    with_speed = coopdrive.parallel_env("intersection-occluded", observe_speed=True, overrides=SHORT)
    obs, _ = with_speed.reset(seed=0)
    assert obs["ego_0"]["speed"].shape == (1,) and obs["ego_0"]["speed"][0] > 0
    np.testing.assert_array_equal(env.action_space("rsu_0").low, np.zeros(32, np.float32))


def test_masks_are_bool_and_map_lanes_fit_the_planner_default():
    from omniv2x.config import PlannerConfig

    from coopdrive.data import schema
    from coopdrive.conventions import MAP_POINTS

    env = coopdrive.parallel_env("intersection-occluded", overrides=("map_rate_hz=1.0", *SHORT))
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step({a: env.action_space(a).sample() * 0 for a in env.agents})
    masks = [(agent, key) for agent in obs for key in obs[agent] if key.endswith("_mask")]
    assert {key for _, key in masks} == {"v2x_mask", "map_mask", "tracks_mask", "egos_mask"}
    for agent, key in masks:
        assert obs[agent][key].dtype == np.bool_, (agent, key)
        assert env.observation_space(agent)[key].dtype == np.bool_, (agent, key)
        assert env.observation_space(agent)[key].contains(obs[agent][key]), (agent, key)
    assert obs["ego_0"]["map_mask"].any()  # a MAP arrived, so the lane count below is a real one
    assert obs["ego_0"]["map"].shape[1] == MAP_POINTS == schema.MAP_POINTS == PlannerConfig().lane_points
