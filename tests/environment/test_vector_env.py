"""The single-ego vector env: batched spaces, lock-step results equal to the single
envs' under the documented seeds, same-step auto-reset, bad arguments, worker processes
(same results, errors re-raised), batched planning and the TorchRL view."""

from __future__ import annotations

import multiprocessing

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

import coopdrive
from coopdrive.config import ConfigError
from coopdrive.environment.checks import EnvInputError
from coopdrive.environment.seeds import learner_stream
from coopdrive.policies.single_ego_vector import SingleEgoVectorEnv

SCENARIO = "intersection-occluded"
SHORT = ("world.duration_s=1.5",)  # 3 policy steps: every world is truncated at the third
N, SEED = 3, 7
OFF_ROAD = np.tile([4.0, 10.0], (6, 1)).astype(np.float32)  # 10 m left per step: off the road in one step
# fork starts a worker in well under a second; spawn (the default) is tested in the slow test
FAST_START = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"


def _action(step: int, i: int) -> np.ndarray:
    """World i's fixed action at ``step``: a different speed per world, a weave per step."""
    return np.tile([2.0 + 0.5 * i, 0.3 * (step % 2)], (6, 1)).astype(np.float32)


def _actions(step: int) -> np.ndarray:
    return np.stack([_action(step, i) for i in range(N)])


def _assert_obs_equal(batched: dict, i: int, single: dict) -> None:
    assert batched.keys() == single.keys()
    for key, value in single.items():
        np.testing.assert_array_equal(batched[key][i], value, err_msg=key)  # bit for bit
        assert np.asarray(batched[key][i]).dtype == np.asarray(value).dtype, key


def _rollout(vec: SingleEgoVectorEnv, steps: int) -> list[tuple]:
    out = [vec.reset()]
    out += [vec.step(_actions(step)) for step in range(steps)]
    return out


@pytest.fixture(scope="module")
def vec_rollout():
    """Reset with SEED and 4 lock-steps (the third auto-resets every world)."""
    vec = coopdrive.vector_env(SCENARIO, num_envs=N, seed=SEED, overrides=SHORT)
    results = _rollout(vec, 4)
    yield vec, results
    vec.close()


def test_spaces_are_the_single_views_batched(vec_rollout):
    vec, results = vec_rollout
    single = coopdrive.gym_env(SCENARIO, rsu="risk", overrides=SHORT)
    assert isinstance(vec, gymnasium.vector.VectorEnv)
    assert vec.num_envs == N
    assert vec.single_observation_space == single.observation_space
    assert vec.single_action_space == single.action_space
    assert vec.observation_space == batch_space(single.observation_space, N)
    assert vec.action_space.shape == (N, 6, 2) and vec.action_space.dtype == np.float32
    assert vec.observation_space["camera"].shape == (N, 2, 3, 64, 192)
    assert vec.observation_space["nav"] == gymnasium.spaces.MultiDiscrete([3] * N)
    assert vec.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    for obs, *_ in results:
        assert vec.observation_space.contains(obs)
    rewards = results[1][1]
    assert rewards.shape == (N,) and rewards.dtype == np.float64


def test_worlds_equal_single_envs_with_the_documented_seeds(vec_rollout):
    """World i is gym_env reset with SEED + i, then (after its auto-reset) SEED + i + N."""
    vec, results = vec_rollout
    for i in range(N):
        single = coopdrive.gym_env(SCENARIO, rsu="risk", overrides=SHORT)
        obs, info = single.reset(seed=SEED + i)
        _assert_obs_equal(results[0][0], i, obs)
        assert results[0][1]["progress_m"][i] == info["progress_m"]
        for step in range(3):
            obs, reward, terminated, truncated, info = single.step(_action(step, i))
            _, vec_reward, vec_term, vec_trunc, vec_info = results[step + 1]
            assert (vec_reward[i], vec_term[i], vec_trunc[i]) == (reward, terminated, truncated)
            if step < 2:
                _assert_obs_equal(results[step + 1][0], i, obs)
                assert vec_info["bytes_received_total"][i] == info["bytes_received_total"]
        assert truncated  # the short scenario's end: the vector env reset world i in that step
        final_obs, final_info = vec_info["final_obs"][i], vec_info["final_info"]
        for key, value in obs.items():
            np.testing.assert_array_equal(final_obs[key], value, err_msg=key)
        assert final_info["progress_m"][i] == info["progress_m"]
        obs, info = single.reset(seed=SEED + i + N)  # its second episode
        _assert_obs_equal(results[3][0], i, obs)
        assert vec_info["progress_m"][i] == info["progress_m"]  # the step's info is the new episode's
        obs, reward, *_ = single.step(_action(3, i))
        _assert_obs_equal(results[4][0], i, obs)
        assert results[4][1][i] == reward
        single.close()
    assert [vec.episode_seed(i) for i in range(N)] == [SEED + i + N for i in range(N)]


def test_same_step_autoreset_marks_only_finished_worlds():
    """World 0 drives off the road (terminated) at every step and is reset in that step;
    the others carry on until the time is up."""
    vec = coopdrive.vector_env(SCENARIO, num_envs=N, seed=SEED, overrides=SHORT)
    vec.reset()
    actions = _actions(0)
    actions[0] = OFF_ROAD
    obs, rewards, terminated, truncated, infos = vec.step(actions)
    assert terminated.tolist() == [True, False, False] and not truncated.any()
    assert infos["_final_obs"].tolist() == [True, False, False]
    assert infos["final_obs"][1] is None and infos["final_obs"][2] is None
    assert infos["final_info"]["off_road"][0] and infos["final_info"]["_off_road"].tolist() == [True, False, False]
    assert not infos["off_road"][0]  # the new episode's first info
    assert vec.episode_index.tolist() == [1, 0, 0] and vec.episode_seed(0) == SEED + N
    single = coopdrive.gym_env(SCENARIO, rsu="risk", overrides=SHORT)
    first, _ = single.reset(seed=SEED + N)
    _assert_obs_equal(obs, 0, first)
    vec.step(actions)
    assert vec.episode_seed(0) == SEED + 2 * N
    vec.reset()  # no seed: every world moves on to its next episode seed
    assert [vec.episode_seed(i) for i in range(N)] == [SEED + 3 * N, SEED + 1 + N, SEED + 2 + N]
    vec.reset(seed=[5, 50, 500])
    assert [vec.episode_seed(i, 2) for i in range(N)] == [5 + 2 * N, 50 + 2 * N, 500 + 2 * N]
    vec.close()
    single.close()


def test_disabled_mode_waits_for_a_masked_reset_with_the_next_seed():
    vec = coopdrive.vector_env(SCENARIO, num_envs=N, seed=SEED, overrides=SHORT, autoreset_mode="Disabled")
    assert vec.metadata["autoreset_mode"] is AutoresetMode.DISABLED
    vec.reset()
    actions = _actions(0)
    actions[0] = OFF_ROAD
    obs, _, terminated, _, infos = vec.step(actions)
    assert terminated.tolist() == [True, False, False] and "final_obs" not in infos
    single = coopdrive.gym_env(SCENARIO, rsu="risk", overrides=SHORT)
    single.reset(seed=SEED)
    last, *_ = single.step(OFF_ROAD)
    _assert_obs_equal(obs, 0, last)  # the finished world's own last observation
    with pytest.raises(RuntimeError, match=r"worlds \[0\] have ended"):
        vec.step(actions)
    before = obs["camera"][1].copy()
    obs, infos = vec.reset(options={"reset_mask": np.array([True, False, False])})
    assert infos["_progress_m"].tolist() == [True, False, False]
    assert vec.episode_seed(0) == SEED + N and vec.episode_index.tolist() == [1, 0, 0]
    first, _ = single.reset(seed=SEED + N)
    _assert_obs_equal(obs, 0, first)
    np.testing.assert_array_equal(obs["camera"][1], before)  # the others carry on
    vec.step(_actions(1))
    with pytest.raises(EnvInputError, match="autoreset_mode=NEXT_STEP is not supported"):
        vec.set_autoreset_mode(AutoresetMode.NEXT_STEP)
    vec.close()
    single.close()


@pytest.mark.parametrize("kwargs, match", [
    ({"num_envs": 0}, r"num_envs=0: expected an int >= 1"),
    ({"num_envs": True}, r"num_envs=True"),
    ({"num_envs": 2, "workers": 3}, r"workers=3 > num_envs=2"),
    ({"num_envs": 2, "workers": 0}, r"workers=0"),
    ({"num_envs": 2, "seed": -1}, r"seed must be None or a non-negative int"),
    ({"num_envs": 2, "start_method": "teleport"}, r"start_method='teleport'"),
])
def test_bad_arguments_are_refused(kwargs, match):
    with pytest.raises(EnvInputError, match=match):
        coopdrive.vector_env(SCENARIO, **kwargs)


@pytest.mark.parametrize("workers", [1, 2])
def test_unknown_scenario_is_refused(workers):
    with pytest.raises(ConfigError, match="no scenario named 'nowhere'"):
        coopdrive.vector_env("nowhere", num_envs=2, workers=workers, start_method=FAST_START)


def test_bad_calls_are_refused():
    vec = coopdrive.vector_env(SCENARIO, num_envs=2, seed=0, overrides=SHORT)
    with pytest.raises(RuntimeError, match=r"step\(\) before reset\(\)"):
        vec.step(np.zeros((2, 6, 2), np.float32))
    vec.reset()
    with pytest.raises(EnvInputError, match=r"has shape \(6, 2\); expected a Box of shape \(2, 6, 2\)"):
        vec.step(np.zeros((6, 2), np.float32))
    with pytest.raises(EnvInputError, match="3 seeds for 2 worlds"):
        vec.reset(seed=[1, 2, 3])
    with pytest.warns(RuntimeWarning, match="clamped"):
        vec.step(np.full((2, 6, 2), 30.0, np.float32))
    vec.close()


def test_two_workers_give_the_one_process_results(vec_rollout):
    _, expected = vec_rollout
    vec = coopdrive.vector_env(SCENARIO, num_envs=N, seed=SEED, workers=2, overrides=SHORT,
                               start_method=FAST_START)
    got = _rollout(vec, 4)
    assert [s.indices for s in vec.shares] == [[0, 1], [2]]
    vec.close()
    assert vec.shares == [] and vec.closed
    for (obs, info), (obs1, info1) in zip([got[0]], [expected[0]]):
        for i in range(N):
            _assert_obs_equal(obs, i, {k: v[i] for k, v in obs1.items()})
        np.testing.assert_array_equal(info["progress_m"], info1["progress_m"])
    for g, e in zip(got[1:], expected[1:]):
        for i in range(N):
            _assert_obs_equal(g[0], i, {k: v[i] for k, v in e[0].items()})
        for a, b in zip(g[1:4], e[1:4]):
            np.testing.assert_array_equal(a, b)
        assert g[4].keys() == e[4].keys()
        for key in ("term_progress", "bytes_received_total", "ttc_s"):
            np.testing.assert_array_equal(g[4][key], e[4][key])


def test_a_workers_exception_is_raised_in_the_parent():
    with pytest.raises(ConfigError, match="no agent named 'nobody'") as caught:
        coopdrive.vector_env(SCENARIO, num_envs=2, workers=2, rsu="nobody", overrides=SHORT,
                             start_method=FAST_START)
    assert any("raised in vector env worker 0 (worlds 0..0)" in note for note in caught.value.__notes__)
    vec = coopdrive.vector_env(SCENARIO, num_envs=2, seed=0, workers=2, overrides=SHORT, start_method=FAST_START)
    vec.reset()
    share = vec.shares[1]
    share.send("step", np.zeros((1, 5, 2)), [None])  # past the parent's check: the worker's env refuses it
    with pytest.raises(EnvInputError, match=r"action of ego_0 has shape \(5, 2\)") as caught:
        share.receive()
    assert any("worker 1 (worlds 1..1)" in note for note in caught.value.__notes__)
    share.send("contexts", False)  # the worker still serves
    (context,) = share.receive()
    assert context.route.shape[1] == 2
    vec.close()


class _RecordingPolicy:
    """An ego policy with ``plan_batch`` that records each batch and plans from its rng."""

    privileged = False
    batches: list[int] = []

    def reset(self, rng):
        self.rng = rng

    @classmethod
    def plan_batch(cls, policies, obs_list, ctx_list):
        cls.batches.append(len(policies))
        assert all(ctx.world is None for ctx in ctx_list)  # not privileged: no ground truth
        assert len(obs_list) == len(policies)
        return [np.tile([p.rng.uniform(1.0, 3.0), 0.0], (6, 1)) for p in policies]


def test_plan_asks_one_batch_and_seeds_each_world_policy():
    _RecordingPolicy.batches = []
    vec = coopdrive.vector_env(SCENARIO, num_envs=N, seed=SEED, overrides=SHORT)
    vec.reset()
    policies = [_RecordingPolicy() for _ in range(N)]
    expected = [np.random.default_rng(learner_stream(SEED + i)).uniform(1.0, 3.0, 2) for i in range(N)]
    plans = [vec.plan(policies)]
    actions = plans[0].copy()
    actions[0] = OFF_ROAD  # world 0 ends its episode: its policy is reset for the next one
    vec.step(actions)
    plans.append(vec.plan(policies))
    assert _RecordingPolicy.batches == [N, N]  # one call for every world at each step
    assert plans[0].shape == (N, 6, 2) and plans[0].dtype == np.float32
    np.testing.assert_array_equal(plans[0][:, 0, 0], np.float32([e[0] for e in expected]))
    np.testing.assert_array_equal(plans[1][1:, 0, 0], np.float32([e[1] for e in expected[1:]]))
    restarted = np.random.default_rng(learner_stream(SEED + N)).uniform(1.0, 3.0)
    assert plans[1][0, 0, 0] == np.float32(restarted)
    with pytest.raises(ValueError, match="2 policies for 3 worlds"):
        vec.plan(policies[:2])
    vec.close()


@pytest.mark.slow  # spawned workers import the package afresh (~10 s on a busy machine)
def test_spawned_workers_give_the_one_process_results(vec_rollout):
    _, expected = vec_rollout
    vec = coopdrive.vector_env(SCENARIO, num_envs=N, seed=SEED, workers=2, overrides=SHORT, start_method="spawn")
    got = _rollout(vec, 4)
    vec.close()
    for g, e in zip(got[1:], expected[1:]):
        np.testing.assert_array_equal(g[0]["camera"], e[0]["camera"])
        np.testing.assert_array_equal(g[1], e[1])


@pytest.mark.slow  # importing torchrl and its automatic info-spec check take ~10 s
def test_torchrl_env_has_batch_size_n_and_passes_check_env_specs():
    import torch
    from torchrl.envs.utils import check_env_specs

    vec = coopdrive.vector_env(SCENARIO, num_envs=2, seed=SEED, overrides=SHORT)
    env = vec.to_torchrl()
    assert env.batch_size == torch.Size([2])
    check_env_specs(env, seed=SEED)

    def straight(td):
        td["action"] = torch.tensor(np.tile([3.0, 0.0], (2, 6, 1)), dtype=torch.float32)
        return td

    td = env.rollout(4, policy=straight, break_when_any_done=False)
    assert td.batch_size == torch.Size([2, 4])
    assert td["next", "truncated"][:, 2].all() and not td["next", "done"][:, [0, 1, 3]].any()
    second = vec.episode_seed(1)  # world 1's episode begun at the rollout's fourth step
    single = coopdrive.gym_env(SCENARIO, rsu="risk", overrides=SHORT)
    single.reset(seed=second - 2)  # the episode before it (seeds step by num_envs)
    for step in range(3):
        obs, *_ = single.step(np.tile([3.0, 0.0], (6, 1)))
    # the transition into the end holds the final observation; the next root the new episode's first
    np.testing.assert_array_equal(td["next", "v2x"][1, 2].numpy(), obs["v2x"])
    np.testing.assert_array_equal(td["next", "camera"][1, 2].numpy(), obs["camera"])
    first, _ = single.reset(seed=second)
    np.testing.assert_array_equal(td["camera"][1, 3].numpy(), first["camera"])
    env.close()
    assert vec.closed


def test_gymnasium_vector_wrappers_accept_it():
    from gymnasium.wrappers.vector import RecordEpisodeStatistics

    vec = RecordEpisodeStatistics(coopdrive.vector_env(SCENARIO, num_envs=2, seed=SEED, overrides=SHORT))
    vec.reset()
    for step in range(3):
        *_, infos = vec.step(np.stack([_action(step, i) for i in range(2)]))
    assert infos["_episode"].tolist() == [True, True]  # it read the same-step mode from the metadata
    assert infos["episode"]["l"].tolist() == [3, 3]
    vec.close()


@pytest.mark.slow  # torch and a planner forward per step
def test_plan_with_the_learned_planner_is_one_forward(tmp_path):
    import torch

    import omniv2x

    torch.set_num_threads(1)
    g = torch.Generator().manual_seed(0)
    model = omniv2x.build_planner(omniv2x.PlannerConfig(
        d_model=32, n_blocks=1, n_heads=2, feature_dim=16, backbone_channels=(4, 8), infra_layers=1, infra_heads=2))
    model.fit_normalizer(torch.tensor([3.0, 0.0]) + 0.3 * torch.randn(64, 6, 2, generator=g))
    folder = omniv2x.save_planner(model, tmp_path / "planner")
    vec = coopdrive.vector_env(SCENARIO, num_envs=N, seed=SEED, overrides=SHORT)
    vec.reset()
    policies = vec.ego_policies("omniv2x", (f"params.checkpoint={folder}", "params.steps=2"))
    forwards = []
    planner = policies[0].model
    original = planner.sample
    planner.sample = lambda batch, **kw: forwards.append(len(batch["nav"])) or original(batch, **kw)
    plans = vec.plan(policies)
    assert forwards == [N] and plans.shape == (N, 6, 2)
    # each world's plan is its own policy's, from its learner stream, to float32 rounding
    for i, policy in enumerate(policies):
        policy.reset(np.random.default_rng(learner_stream(SEED + i)))
        np.testing.assert_allclose(plans[i], policy.plan(vec._obs[i], None), rtol=1e-5, atol=1e-5)
    vec.close()
