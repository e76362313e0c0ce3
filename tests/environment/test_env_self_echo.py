"""The env's on-board unit drops the ego's own echo from obs["v2x"] (tokens.self_echo =
"drop", the default) and leaves it in with "keep"."""

from __future__ import annotations

import numpy as np
import pytest

from coopdrive.config import ConfigError
from coopdrive.environment.parallel import CoopDriveEnv
from coopdrive.policies.team import PolicyTeam
from coopdrive.v2x.tokens import self_echo_rows

STEPS, SEED = 4, 0  # on seed 0 of intersection-occluded the RSU tracks ego_0 from the second step


def _echoes(mode: str) -> list[int]:
    """Real ego_0 tokens inside its own box grown by 1 m, per step."""
    env = CoopDriveEnv("intersection-occluded", overrides=(f"tokens.self_echo={mode}",))
    team = PolicyTeam(env, "expert", "rsu-all")
    obs, _ = team.reset(SEED)
    length, width = env.scenario.egos[0].size_m[:2]
    counts = []
    for _ in range(STEPS):
        obs, *_ = env.step(team.actions(obs))
        o = obs["ego_0"]
        assert o["v2x_mask"].dtype == np.bool_
        counts.append(int((self_echo_rows(o["v2x"], length, width, 1.0) & o["v2x_mask"]).sum()))
    return counts


def test_drop_leaves_no_token_on_the_ego():
    assert _echoes("drop") == [0] * STEPS


def test_keep_leaves_the_echo_the_rsu_sent_back():
    assert sum(_echoes("keep")) >= 2


def test_bad_self_echo_setting_names_the_key():
    with pytest.raises(ConfigError, match="self_echo"):
        CoopDriveEnv("intersection-occluded", overrides=("tokens.self_echo=maybe",))
