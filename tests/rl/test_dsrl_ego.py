"""A DSRL run drives as the omniv2x ego: with ``params.noise_policy`` the shipped planner
integrates the noise policy's draw (its mean with noise_scale 0); a fresh noise policy is
the planner's own N(0, I); a folder without a noise policy is refused by name."""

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
    mean_ego = make_agent("omniv2x", role="ego", overrides=("params.steps=4", "params.noise_scale=0",
                                                            f"params.noise_policy={tmp_path}"))
    env = CoopDriveEnv("intersection-occluded", observe_ego_status=True)
    obs, _ = env.reset(seed=3)
    mean_ego.reset(np.random.default_rng(0))
    plan = mean_ego.plan(obs["ego_0"], None)
    batch = collate([mean_ego.inputs(obs["ego_0"])])
    with torch.no_grad():
        loc, scale = policy.parameters_of(batch)
        expected = plain.model.sample(batch, steps=4, noise=loc)[0].numpy()
    assert float(loc.abs().sum()) > 0  # a real steer, not the zero noise
    np.testing.assert_allclose(plan, expected, atol=1e-5)
    mean_ego.reset(np.random.default_rng(99))  # the mean does not depend on the generator
    np.testing.assert_allclose(mean_ego.plan(obs["ego_0"], None), plan, atol=1e-6)
    # noise_scale 1 samples the policy: loc + scale * eps, eps from the ego's own generator
    ego = make_agent("omniv2x", role="ego", overrides=("params.steps=4", f"params.noise_policy={tmp_path}"))
    ego.reset(np.random.default_rng(5))
    eps = torch.randn((1, 6, 2), generator=torch.Generator().manual_seed(int(
        np.random.default_rng(5).integers(0, 2 ** 63 - 1))))
    with torch.no_grad():
        drawn = plain.model.sample(batch, steps=4, noise=loc + scale * eps)[0].numpy()
    np.testing.assert_allclose(ego.plan(obs["ego_0"], None), drawn, atol=1e-5)


def test_a_fresh_noise_policy_is_the_planners_own_noise():
    plain = make_agent("omniv2x", role="ego")
    policy = NoisePolicy(plain.model, ())
    env = CoopDriveEnv("intersection-occluded", observe_ego_status=True)
    obs, _ = env.reset(seed=1)
    with torch.no_grad():
        loc, scale = policy.parameters_of(collate([plain.inputs(obs["ego_0"])]))
    assert torch.equal(loc, torch.zeros_like(loc))
    torch.testing.assert_close(scale, torch.ones_like(scale))


def test_a_folder_without_a_noise_policy_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=f"holds no {WEIGHTS_FILE}"):
        make_agent("omniv2x", role="ego", overrides=(f"params.noise_policy={tmp_path}",))
    save_file({"critic.0.weight": torch.zeros(1)}, tmp_path / WEIGHTS_FILE)
    with pytest.raises(ConfigError, match="has no noise policy"):
        make_agent("omniv2x", role="ego", overrides=(f"params.noise_policy={tmp_path}",))
