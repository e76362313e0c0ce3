"""The ``omniv2x`` ego policy: a tiny planner checkpoint driving closed-loop episodes
through PolicyTeam, seeded plans, one batched forward per step, observation only."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import omniv2x
from coopdrive.config import ConfigError
from coopdrive.environment.parallel import CoopDriveEnv
from coopdrive.policies import make_agent
from coopdrive.policies.omniv2x_ego import SHIPPED_CHECKPOINT, Omniv2xEgo
from coopdrive.policies.team import PolicyTeam

torch.set_num_threads(1)  # the machine's cores are shared

SHORT = ("world.duration_s=2.0",)  # 4 policy steps


def _save_tiny_planner(folder, **overrides):
    """A tiny planner for the gym's 64 x 192 camera, its weights perturbed so that its plans
    depend on the context (at initialisation the flow's zero gates ignore it)."""
    g = torch.Generator().manual_seed(0)
    model = omniv2x.build_planner(omniv2x.PlannerConfig(
        d_model=32, n_blocks=1, n_heads=2, feature_dim=16, backbone_channels=(4, 8), infra_layers=1,
        infra_heads=2, **overrides))
    model.fit_normalizer(torch.tensor([3.0, 0.0]) + 0.3 * torch.randn(64, 6, 2, generator=g))
    with torch.no_grad():
        for p in model.parameters():
            if p.requires_grad:
                p.add_(0.2 * torch.randn(p.shape, generator=g))
    return omniv2x.save_planner(model, folder)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return _save_tiny_planner(tmp_path_factory.mktemp("planner") / "planner")


def _overrides(checkpoint, *more):
    return (f"params.checkpoint={checkpoint}", "params.steps=4", *more)


def _episodes(checkpoint, seeds):
    """Every step's ego plans of a 3-step closed-loop episode per seed (one env, reset per seed)."""
    env = CoopDriveEnv("intersection-occluded", overrides=("world.duration_s=1.5",))
    team = PolicyTeam(env, "omniv2x", "rsu-all", ego_overrides=_overrides(checkpoint))
    out = []
    for seed in seeds:
        obs, _ = team.reset(seed)
        plans = []
        while env.agents:
            actions = team.actions(obs)
            plans.append(np.stack([actions[n] for n in env.ego_names if n in actions]))
            obs, *_ = env.step(actions)
        out.append(plans)
    return out


def test_closed_loop_plans_are_finite_float32_and_fixed_by_the_seed(checkpoint):
    a, b, c = _episodes(checkpoint, (0, 0, 1))
    assert len(a) == 3
    for plan in a:
        assert plan.shape == (1, 6, 2) and plan.dtype == np.float32 and np.isfinite(plan).all()
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])


def test_a_batched_step_equals_each_ego_planning_alone(checkpoint):
    env = CoopDriveEnv("multi-cav-intersection", overrides=SHORT)
    team = PolicyTeam(env, "omniv2x", "rsu-all", ego_overrides=_overrides(checkpoint))
    obs, _ = team.reset(4)
    obs, *_ = env.step(team.actions(obs))  # V2X tokens arrive from the second step on
    policies = [team.egos[n] for n in env.ego_names]
    states = [p.generator.get_state() for p in policies]
    batched = Omniv2xEgo.plan_batch(policies, [obs[n] for n in env.ego_names], [None] * len(policies))
    for p, state in zip(policies, states):
        p.generator.set_state(state)
    alone = [p.plan(obs[n], None) for p, n in zip(policies, env.ego_names)]
    assert len(batched) == 3 and not np.allclose(batched[0], batched[1])
    for x, y in zip(batched, alone):
        np.testing.assert_allclose(x, y, atol=2e-4, rtol=0)


def test_the_team_makes_one_forward_per_step_for_all_egos(checkpoint, monkeypatch):
    calls = []
    sample = omniv2x.FlowPlanner.sample

    def counted(self, batch, *args, **kwargs):
        calls.append(int(batch["nav"].shape[0]))
        return sample(self, batch, *args, **kwargs)

    monkeypatch.setattr(omniv2x.FlowPlanner, "sample", counted)
    env = CoopDriveEnv("multi-cav-intersection", overrides=("world.duration_s=1.5",))
    team = PolicyTeam(env, "omniv2x", "rsu-all", ego_overrides=_overrides(checkpoint))
    obs, _ = team.reset(0)
    steps = 0
    while env.agents:
        before = len(calls)
        obs, *_ = env.step(team.actions(obs))
        assert calls[before:] == [3]  # one forward, a batch of the 3 egos
        steps += 1
    assert steps == 3


class _Forbidden:
    """A context no observation-only policy may open."""

    def __getattr__(self, name):
        raise AssertionError(f"the omniv2x policy read ctx.{name}")


def test_it_plans_from_the_observation_alone(checkpoint):
    env = CoopDriveEnv("intersection-occluded", overrides=SHORT)
    policy = make_agent("omniv2x", role="ego", overrides=_overrides(checkpoint))
    obs, _ = env.reset(seed=2)
    policy.reset(np.random.default_rng(0))
    plan = policy.plan(obs["ego_0"], _Forbidden())
    assert plan.shape == (6, 2) and plan.dtype == np.float32 and np.isfinite(plan).all()


def test_without_v2x_the_batch_has_no_v2x_keys(checkpoint, tmp_path):
    obs = CoopDriveEnv("intersection-occluded", overrides=SHORT).reset(seed=2)[0]["ego_0"]
    with_v2x = make_agent("omniv2x", role="ego", overrides=_overrides(checkpoint)).inputs(obs)
    without = make_agent("omniv2x-no-v2x", role="ego", overrides=_overrides(checkpoint)).inputs(obs)
    assert set(with_v2x) == {"camera", "nav", "v2x", "v2x_mask"}  # the checkpoint has no use_map
    assert with_v2x["v2x_mask"].dtype == torch.bool and with_v2x["nav"].dtype == torch.int64
    assert set(without) == {"camera", "nav"}
    # a planner trained with the map gets the lanes, resampled to its lane points
    mapped = _save_tiny_planner(tmp_path / "mapped", use_map=True, lane_points=5)
    inputs = make_agent("omniv2x", role="ego", overrides=_overrides(mapped)).inputs(obs)
    assert tuple(inputs["map"].shape) == (32, 5, 2) and inputs["map_mask"].dtype == torch.bool
    off = make_agent("omniv2x", role="ego", overrides=_overrides(mapped, "params.map=false")).inputs(obs)
    assert "map" not in off and "map_mask" not in off


def test_the_planner_is_loaded_once_per_checkpoint(checkpoint):
    a = make_agent("omniv2x", role="ego", overrides=_overrides(checkpoint))
    b = make_agent("omniv2x-no-v2x", role="ego", overrides=_overrides(checkpoint))
    assert a.model is b.model


def test_a_missing_checkpoint_names_its_path_and_how_to_make_one(tmp_path):
    missing = tmp_path / "no-planner"
    with pytest.raises(ConfigError, match="coopdrive train") as err:
        make_agent("omniv2x", role="ego", overrides=(f"params.checkpoint={missing}",))
    assert str(missing) in str(err.value)
    if not (SHIPPED_CHECKPOINT / "config.json").is_file():
        with pytest.raises(ConfigError, match="shipped planner checkpoint") as err:
            make_agent("omniv2x", role="ego")
        assert str(SHIPPED_CHECKPOINT) in str(err.value)


def test_bad_params_are_named(checkpoint):
    with pytest.raises(ConfigError, match="steps=0"):
        make_agent("omniv2x", role="ego", overrides=_overrides(checkpoint, "params.steps=0"))
    with pytest.raises(ConfigError, match="device='tpu'"):
        make_agent("omniv2x", role="ego", overrides=_overrides(checkpoint, "params.device=tpu"))


@pytest.mark.slow  # a 1-episode collect: 3 to 7 s
def test_it_builds_the_tensors_the_dataset_builds_from_the_logged_row(checkpoint, tmp_path):
    from coopdrive.data.collect import collect
    from coopdrive.data.dataset import LogDataset
    from coopdrive.data.env_source import EnvEpisodeSource, replay_context
    from coopdrive.data.sources import plan_specs
    from coopdrive.scenario import load_scenario

    overrides = ("world.duration_s=6.0",)  # 12 steps, the first 6 with a complete 3 s future
    source = EnvEpisodeSource("intersection-occluded", "expert", "rsu-all", overrides)
    (spec,) = plan_specs("intersection-occluded", {}, 1, base_seed=7)
    replay = {"intersection-occluded": replay_context(load_scenario("intersection-occluded", overrides))}
    collect(tmp_path / "log", source, [spec], replay=replay, progress=False)
    ds = LogDataset(tmp_path / "log", split="all")
    # the same episode online: the expert drives, the omniv2x policy builds its batch of each step
    env = CoopDriveEnv("intersection-occluded", overrides=overrides)
    team = PolicyTeam(env, "expert", "rsu-all")
    policy = make_agent("omniv2x", role="ego", overrides=_overrides(checkpoint))
    obs, _ = team.reset(spec.seed)
    online = []
    for _ in range(len(ds)):
        online.append(policy.inputs(obs["ego_0"]))
        obs, *_ = env.step(team.actions(obs))
    assert len(ds) == 6 and sum(int(x["v2x_mask"].sum()) for x in online) > 0  # the RSU's objects arrived
    for i, mine in enumerate(online):
        item = ds[i]
        assert ds.extras(i)["step"] == i and set(mine) == set(item) - {"disp"}
        for key, value in mine.items():
            assert value.dtype == item[key].dtype and value.shape == item[key].shape, key
            assert torch.equal(value, item[key]), key
