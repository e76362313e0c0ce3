"""The ``observe_ego_status`` option passes the ecosystem's checks, in both env views, and
leaves the default observation alone. (That a log of the same episode gives the same
values: tests/data/test_data_ego_status.py.)"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import coopdrive

SHORT = ("world.duration_s=3",)


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pettingzoo's advisory warnings about Dict spaces
        yield


def test_the_option_passes_the_parallel_api_test():
    parallel_api_test(coopdrive.parallel_env("intersection-occluded", observe_ego_status=True,
                                             overrides=SHORT), num_cycles=4)


def test_the_single_ego_view_passes_it_through():
    from gymnasium.utils.env_checker import check_env

    single = coopdrive.gym_env("intersection-occluded", rsu="risk", observe_ego_status=True, overrides=SHORT)
    check_env(single, skip_render_check=True)
    obs, _ = single.reset(seed=0)
    assert obs["ego_status"].shape == (2,) and obs["ego_status"].dtype == np.float32
    assert obs["ego_status"][0] > 0 and obs["ego_status"][1] == 0.0  # moving, no previous step yet


def test_off_by_default():
    env = coopdrive.parallel_env("intersection-occluded", overrides=SHORT)
    assert "ego_status" not in env.observation_space("ego_0").spaces
    obs, _ = env.reset(seed=0)
    assert "ego_status" not in obs["ego_0"]
