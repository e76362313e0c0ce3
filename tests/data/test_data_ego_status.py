"""The ego status [speed, acceleration]: one definition, and the env and a log of the same
episode give the same values, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from coopdrive.data import LogDataset
from coopdrive.data.collect import collect
from coopdrive.data.env_source import EnvEpisodeSource
from coopdrive.data.sources import plan_specs
from coopdrive.environment.ego_status import ego_status, ego_status_of_rows
from coopdrive.environment.parallel import CoopDriveEnv
from coopdrive.policies.team import PolicyTeam
from data_fixtures import EGO_ONLY_SOURCE, make_log

SCENARIO = "multi-cav-intersection"  # several egos: the previous speed is tracked per ego
SHORT = ("world.duration_s=5",)  # 10 policy steps; the first 4 have a full 3 s future


def test_the_definition():
    np.testing.assert_array_equal(ego_status(8.5, None), np.array([8.5, 0.0], np.float32))
    np.testing.assert_array_equal(ego_status(9.0, 8.5), np.array([9.0, 1.0], np.float32))
    np.testing.assert_array_equal(ego_status(7.0, 8.0), np.array([7.0, -2.0], np.float32))
    assert ego_status(3.3, 3.0).dtype == np.float32


def test_rows_find_their_previous_step_whatever_their_order():
    episode, agent = [0, 0, 0, 1, 0], ["ego_0", "ego_1", "ego_0", "ego_0", "ego_1"]
    step, speed = [1, 0, 0, 0, 1], [5.0, 2.0, 4.0, 9.0, 3.0]
    out = ego_status_of_rows(episode, agent, step, speed)
    np.testing.assert_array_equal(out, np.array([[5, 2], [2, 0], [4, 0], [9, 0], [3, 2]], np.float32))
    with pytest.raises(ValueError, match="episode 0, ego_0: no row for step 1"):
        ego_status_of_rows([0, 0], ["ego_0", "ego_0"], [0, 2], [1.0, 2.0])


def test_the_dataset_adds_it_only_when_asked(tmp_path):
    make_log(tmp_path, EGO_ONLY_SOURCE, 1)
    assert "ego_status" not in LogDataset(tmp_path, split="all")[0]
    ds = LogDataset(tmp_path, split="all", ego_status=True)
    for i in range(len(ds)):
        status, extras = ds[i]["ego_status"], ds.extras(i)
        assert status.dtype.is_floating_point and tuple(status.shape) == (2,)
        assert status[0].item() == np.float32(extras["speed_mps"])
        assert status[1].item() == 0.0  # the synthetic egos keep their speed


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    """One short env episode, logged, and the ego_status the env observed at each step."""
    out = tmp_path_factory.mktemp("log")
    source = EnvEpisodeSource(SCENARIO, "expert", "rsu-risk", SHORT)
    specs = plan_specs(SCENARIO, {"overrides": list(SHORT)}, episodes=1, base_seed=3)
    collect(out, source, specs, workers=1, progress=False)
    env = CoopDriveEnv(SCENARIO, observe_ego_status=True, overrides=SHORT)
    team = PolicyTeam(env, "expert", "rsu-risk")
    obs, _ = team.reset(specs[0].seed)  # the same seed and policies: the same episode
    observed, step = {}, 0
    while env.agents:
        for name in env.ego_names:
            if name in obs:
                assert env.observation_space(name).contains(obs[name])
                observed[(step, name)] = obs[name]["ego_status"]
        obs, *_ = env.step(team.actions(obs))
        step += 1
    return out, observed


def test_the_env_and_the_log_give_the_same_ego_status(episode):
    out, observed = episode
    ds = LogDataset(out, split="all", ego_status=True)
    assert len(ds) >= 4
    seen = set()
    for i in range(len(ds)):
        extras = ds.extras(i)
        key = (extras["step"], extras["agent"])
        np.testing.assert_array_equal(ds[i]["ego_status"].numpy(), observed[key])
        seen.add(key)
    assert len({agent for _, agent in seen}) >= 2
    assert {step for step, _ in seen} >= {0, 1, 2, 3}


def test_the_env_starts_at_zero_acceleration_and_then_measures_it(episode):
    _, observed = episode
    for (step, _), status in observed.items():
        assert status.shape == (2,) and status.dtype == np.float32
        if step == 0:
            assert status[0] > 0 and status[1] == 0.0
    accel = np.array([s[1] for (step, _), s in observed.items() if step > 0])
    assert np.abs(accel).max() > 0.1  # the expert changes speed within 5 s
    for (step, name), status in observed.items():
        if step > 0:
            np.testing.assert_array_equal(status, ego_status(status[0], observed[(step - 1, name)][0]))
