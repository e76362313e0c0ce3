"""Bad seeds and actions are refused with EnvInputError naming the seed or the agent and
what is allowed, before the world moves; the accepted forms give identical episodes."""

from __future__ import annotations

import re

import numpy as np
import pytest

import coopdrive
from coopdrive.environment.checks import EnvInputError

SHORT = ("world.duration_s=6",)
CRUISE = np.tile([3.0, 0.0], (6, 1)).astype(np.float32)  # 6 m/s straight ahead
EGO_SPACE = r"expected a Box of shape \(6, 2\), dtype float32, columns in \[-5, 20\], \[-10, 10\]"
RSU_SPACE = r"expected a Box of shape \(32,\), dtype float32, each in \[0, 1\]"


@pytest.fixture(scope="module")
def env():
    return coopdrive.parallel_env("intersection-occluded", overrides=SHORT)


def actions_for(env) -> dict:
    return {a: CRUISE if a.startswith("ego") else np.ones(32, np.float32) for a in env.agents}


@pytest.mark.parametrize("seed, why", [
    (-1, ""),
    (np.int64(-3), ""),
    (1.5, ", not float"),
    ("7", ", not str"),
    (True, ", not bool"),
    (np.bool_(True), ", not bool"),
])
def test_bad_seeds_are_refused_naming_the_seed(env, seed, why):
    with pytest.raises(EnvInputError, match=rf"^{re.escape(f'reset(seed={seed!r})')}: seed must be None or a non-negative int{why}$"):
        env.reset(seed=seed)


def test_the_error_is_both_a_value_and_a_type_error(env):
    with pytest.raises(ValueError):
        env.reset(seed=-1)
    with pytest.raises(TypeError):
        env.reset(seed="7")


def test_numpy_integer_seeds_give_the_same_episode_as_python_ints(env):
    a, _ = env.reset(seed=np.uint32(3))
    b, _ = env.reset(seed=3)
    np.testing.assert_array_equal(a["ego_0"]["camera"], b["ego_0"]["camera"])
    np.testing.assert_array_equal(a["rsu_0"]["tracks"], b["rsu_0"]["tracks"])


@pytest.mark.parametrize("agent, action, what, space", [
    ("ego_0", [3.0, 0.0], r"has shape \(2,\)", EGO_SPACE),
    ("ego_0", "forward", "is a str", EGO_SPACE),
    ("ego_0", {}, "is a dict", EGO_SPACE),
    ("ego_0", True, "is a bool", EGO_SPACE),
    ("ego_0", 3.0, "is a float", EGO_SPACE),
    ("ego_0", CRUISE.astype(np.complex64), r"has dtype complex64 \(not real numbers\)", EGO_SPACE),
    ("ego_0", CRUISE.astype(str), r"has dtype <U32 \(not real numbers\)", EGO_SPACE),
    ("ego_0", CRUISE.astype(bool), r"has dtype bool \(not real numbers\)", EGO_SPACE),
    ("ego_0", [[3.0, 0.0]] * 5 + [[3.0]], "is not an array", EGO_SPACE),
    ("ego_0", [[3.0, None]] * 6, r"has dtype object \(not real numbers\)", EGO_SPACE),
    ("ego_0", np.zeros((5, 2)), r"has shape \(5, 2\)", EGO_SPACE),
    ("ego_0", CRUISE.T, r"has shape \(2, 6\)", EGO_SPACE),
    ("ego_0", np.where(np.eye(6, 2) > 0, np.nan, CRUISE), "contains NaN or inf", EGO_SPACE),
    ("ego_0", np.full((6, 2), -np.inf), "contains NaN or inf", EGO_SPACE),
    ("rsu_0", [0.5, 0.5], r"has shape \(2,\)", RSU_SPACE),
    ("rsu_0", "all", "is a str", RSU_SPACE),
    ("rsu_0", {}, "is a dict", RSU_SPACE),
    ("rsu_0", False, "is a bool", RSU_SPACE),
    ("rsu_0", np.ones(32, np.complex128), r"has dtype complex128 \(not real numbers\)", RSU_SPACE),
    ("rsu_0", np.array(["1"] * 32), r"has dtype <U1 \(not real numbers\)", RSU_SPACE),
    ("rsu_0", np.full(32, np.nan), "contains NaN or inf", RSU_SPACE),
])
def test_bad_actions_name_the_agent_and_the_space_and_leave_the_world_untouched(env, agent, action, what, space):
    env.reset(seed=0)
    before = env.world.time_s
    actions = actions_for(env)
    actions[agent] = action
    with pytest.raises(EnvInputError, match=rf"^action of {agent} {what}.*; {space}"):
        env.step(actions)
    assert env.world.time_s == before


def test_step_before_reset_says_so():
    fresh = coopdrive.parallel_env("intersection-occluded", overrides=SHORT)
    with pytest.raises(RuntimeError, match=r"step\(\) called before reset\(\)"):
        fresh.step({})


def observations_after(env, ego, rsu, steps: int = 2):
    env.reset(seed=5)
    out = []
    for _ in range(steps):
        obs, rewards, *_ = env.step({"ego_0": ego, "rsu_0": rsu})
        out.append((obs["ego_0"]["v2x"], obs["ego_0"]["camera"], obs["rsu_0"]["tracks"], rewards["ego_0"]))
    return out


def test_lists_and_other_real_dtypes_give_the_same_episode_as_float32_arrays(env):
    reference = observations_after(env, CRUISE, np.ones(32, np.float32))
    for ego, rsu in [(CRUISE.tolist(), [1.0] * 32),
                     (tuple(map(tuple, CRUISE.tolist())), np.ones(32, np.int64)),
                     (CRUISE.astype(np.float64), np.ones(32, np.uint8))]:
        for got, want in zip(observations_after(env, ego, rsu), reference):
            for g, w in zip(got, want):
                np.testing.assert_array_equal(g, w)
