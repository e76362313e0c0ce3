"""A DSRL run drives as the omniv2x ego: with ``params.noise_policy`` the shipped planner
integrates the noise policy's mean, not a random draw; a folder without a noise policy
is refused by name."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from coopdrive.config import ConfigError
from coopdrive.environment.parallel import CoopDriveEnv
from coopdrive.planner_inputs import collate
from coopdrive.policies import make_agent
from coopdrive.policies.noise_policy import PREFIX, WEIGHTS_FILE, NoisePolicy


def test_the_ego_plans_from_the_noise_policys_mean(tmp_path):
    plain = make_agent("omniv2x", role="ego", overrides=("params.steps=4",))
    torch.manual_seed(0)
    policy = NoisePolicy(plain.model, ())
    with torch.no_grad():
        for p in policy.mlp.parameters():
            p.normal_(0, 0.3)
    save_file({PREFIX + k: v.contiguous() for k, v in policy.mlp.state_dict().items()}, tmp_path / WEIGHTS_FILE)
    ego = make_agent("omniv2x", role="ego", overrides=("params.steps=4", f"params.noise_policy={tmp_path}"))
    env = CoopDriveEnv("intersection-occluded", observe_ego_status=True)
    obs, _ = env.reset(seed=3)
    ego.reset(np.random.default_rng(0))
    plan = ego.plan(obs["ego_0"], None)
    batch = collate([ego.inputs(obs["ego_0"])])
    with torch.no_grad():
        noise = policy.mean(batch)
        expected = plain.model.sample(batch, steps=4, noise=noise)[0].numpy()
    assert float(noise.abs().sum()) > 0  # a real steer, not the zero noise
    np.testing.assert_allclose(plan, expected, atol=1e-5)
    ego.reset(np.random.default_rng(99))  # the noise no longer comes from the generator
    np.testing.assert_allclose(ego.plan(obs["ego_0"], None), plan, atol=1e-6)


def test_a_folder_without_a_noise_policy_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=f"holds no {WEIGHTS_FILE}"):
        make_agent("omniv2x", role="ego", overrides=(f"params.noise_policy={tmp_path}",))
    save_file({"critic.0.weight": torch.zeros(1)}, tmp_path / WEIGHTS_FILE)
    with pytest.raises(ConfigError, match="has no noise policy"):
        make_agent("omniv2x", role="ego", overrides=(f"params.noise_policy={tmp_path}",))
