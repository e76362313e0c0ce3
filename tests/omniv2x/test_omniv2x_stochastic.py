"""The stochastic sampler's exact log-probability, and its one-pass re-scoring for RL."""

import math

import pytest
import torch
from torch.distributions import Normal

import omniv2x
from omniv2x_fixtures import gen, make_batch, randomize, tiny_config


def independent_log_prob(model, batch, chain, std):
    """log N(x_0; 0, I) + sum_k log N(x_{k+1}; x_k + v(x_k, t_k) / K, std_k^2), step by step,
    through the per-row conditioning path (not the sampler's precomputed grid)."""
    K = chain.shape[1] - 1
    plan = model.plan_context(batch)
    total = Normal(0.0, 1.0).log_prob(chain[:, 0]).sum(dim=(1, 2))
    for k in range(K):
        mean = chain[:, k] + model.velocity_at(chain[:, k], k / K, plan) / K
        total = total + Normal(mean, std[:, k]).log_prob(chain[:, k + 1]).sum(dim=(1, 2))
    return total


@pytest.fixture
def setup():
    torch.manual_seed(0)
    cfg = tiny_config()
    model = randomize(omniv2x.build_planner(cfg)).eval()
    model.fit_normalizer(make_batch(cfg, B=64, seed=9)["disp"])
    return model, make_batch(cfg, B=4, disp=False)


@pytest.mark.parametrize("steps", [1, 4])
def test_log_prob_equals_the_sum_of_its_gaussian_steps(setup, steps):
    model, batch = setup
    schedule = torch.linspace(0.24, 0.10, steps)
    out = model.sample_stochastic(batch, noise_std=schedule, steps=steps, generator=gen(5))
    assert out.chain.shape == (4, steps + 1, 6, 2) and out.step_log_prob.shape == (4, steps + 1)
    std = schedule.view(1, steps, 1, 1).expand(4, steps, 6, 2)
    with torch.no_grad():
        expected = independent_log_prob(model, batch, out.chain, std)
    torch.testing.assert_close(out.log_prob, expected, atol=1e-4, rtol=1e-5)
    torch.testing.assert_close(out.log_prob, out.step_log_prob.sum(1))
    torch.testing.assert_close(out.disp, model.normalizer.denormalize(out.chain[:, -1]))


def test_one_pass_rescoring_matches_and_has_gradients(setup):
    model, batch = setup
    std = 0.05 + 0.2 * torch.rand(4, 4, 6, 2, generator=gen(1))  # per sample, step, entry
    out = model.sample_stochastic(batch, noise_std=std, steps=4, generator=gen(2))
    model.train()
    log_prob, step_lp = model.chain_log_prob(batch, out.chain, std)
    torch.testing.assert_close(log_prob.detach(), out.log_prob, atol=1e-4, rtol=1e-5)
    torch.testing.assert_close(step_lp.detach(), out.step_log_prob, atol=1e-4, rtol=1e-5)
    log_prob.sum().backward()
    grads = [p.grad for p in model.blocks.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert any(g.abs().sum() > 0 for g in grads)


def test_exact_values_for_a_zero_velocity_chain():
    cfg = tiny_config()
    model = omniv2x.build_planner(cfg).eval()  # zero-initialised output layer: v = 0
    out = model.sample_stochastic(make_batch(cfg, B=2), noise_std=0.5, steps=3, generator=gen())
    steps = out.chain[:, 1:] - out.chain[:, :-1]  # pure noise, N(0, 0.25)
    n = 6 * 2
    prior = -0.5 * (out.chain[:, 0] ** 2).sum((1, 2)) - 0.5 * n * math.log(2 * math.pi)
    gauss = (-0.5 * (steps / 0.5) ** 2).sum((1, 2, 3)) - 3 * n * (math.log(0.5)
                                                                  + 0.5 * math.log(2 * math.pi))
    torch.testing.assert_close(out.log_prob, prior + gauss, atol=1e-4, rtol=1e-5)


def test_tiny_noise_recovers_the_deterministic_sampler(setup):
    model, batch = setup
    plain = model.sample(batch, steps=4, generator=gen(8))
    noisy = model.sample_stochastic(batch, noise_std=1e-6, steps=4, generator=gen(8))
    torch.testing.assert_close(noisy.disp, plain, atol=1e-4, rtol=0)


def test_chain_log_prob_prefers_the_chain_it_generated(setup):
    model, batch = setup
    out = model.sample_stochastic(batch, noise_std=0.1, steps=4, generator=gen(3))
    shuffled = out.chain[torch.tensor([1, 2, 3, 0])]  # the same chains, wrong contexts
    with torch.no_grad():
        own, _ = model.chain_log_prob(batch, out.chain, 0.1)
        other, _ = model.chain_log_prob(batch, shuffled, 0.1)
    assert own.sum() > other.sum()


def test_noise_std_validation(setup):
    model, batch = setup
    with pytest.raises(ValueError, match="noise_std must be > 0"):
        model.sample_stochastic(batch, noise_std=0.0, steps=2)
    with pytest.raises(ValueError, match="per-step schedule and needs 2 entries, got 3"):
        model.sample_stochastic(batch, noise_std=torch.ones(3), steps=2)
    with pytest.raises(ValueError, match=r"broadcastable to \(4, 2, 6, 2\)"):
        model.sample_stochastic(batch, noise_std=torch.ones(5, 2, 6, 2), steps=2)
    with pytest.raises(ValueError, match=r"chain must be \(B, K\+1, H, 2\)"):
        model.chain_log_prob(batch, torch.zeros(4, 1, 6, 2), 0.1)
