"""The RL policies over the flow planner. The ReinFlow actor (a TorchRL ProbabilisticActor
over the noisy chain): before any update the PPO ratio is exactly 1, the loss's gradients
reach the velocity field and the noise head, the deterministic sample is the planner's
own noise-free plan. The critic reads the shared encoder detached; DSRL steers the
frozen planner's noise."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "omniv2x"))
from omniv2x_fixtures import make_batch, randomize, tiny_config

import omniv2x
from coopdrive.rl.actor import NoiseHead, ReinFlowChain, plan_of, reinflow_actor


@pytest.fixture
def setup():
    from tensordict import TensorDict

    torch.manual_seed(0)
    cfg = tiny_config()
    planner = randomize(omniv2x.build_planner(cfg)).eval()
    planner.fit_normalizer(make_batch(cfg, B=64, seed=9)["disp"])
    batch = make_batch(cfg, B=5, seed=1, disp=False)
    keys = sorted(batch)
    actor = reinflow_actor(planner, keys)
    return planner, actor, TensorDict(batch, batch_size=[5]), keys


def test_a_rollout_stores_the_chain_and_its_log_prob(setup):
    planner, actor, td, _ = setup
    out = actor(td.clone())
    chain, lp, sigma = out["chain"], out["chain_log_prob"], out["sigma"]
    assert chain.shape == (5, 5, planner.cfg.horizon, 2) and lp.shape == (5,) and torch.isfinite(lp).all()
    assert torch.all((sigma >= 0.10) & (sigma <= 0.24)) and torch.allclose(sigma, torch.full_like(sigma, 0.17))
    assert plan_of(planner, chain).shape == (5, planner.cfg.horizon, 2)


def test_the_ppo_ratio_is_exactly_one_before_the_first_update(setup):
    from torchrl.objectives import ClipPPOLoss

    _, actor, td, _ = setup
    with torch.no_grad():  # a rollout, as a collector runs it
        data = actor(td.clone())
    data["advantage"] = torch.randn(5, 1, generator=torch.Generator().manual_seed(3))
    loss = ClipPPOLoss(actor, None, clip_epsilon=0.01, entropy_bonus=False)
    loss.set_keys(action="chain", sample_log_prob="chain_log_prob", advantage="advantage")
    out = loss(data)
    assert float(out["kl_approx"]) == 0.0 and float(out["clip_fraction"]) == 0.0
    assert torch.equal(out["loss_objective"], -data["advantage"].mean())
    # the re-scored log-probability is the stored one, bit for bit
    assert torch.equal(actor.get_dist(data).log_prob(data["chain"]), data["chain_log_prob"])


def test_the_loss_reaches_the_velocity_field_and_the_noise_head(setup):
    from torchrl.objectives import ClipPPOLoss

    planner, actor, td, _ = setup
    with torch.no_grad():
        data = actor(td.clone())
    data["advantage"] = torch.ones(5, 1)
    loss = ClipPPOLoss(actor, None, clip_epsilon=0.01, entropy_bonus=False)
    loss.set_keys(action="chain", sample_log_prob="chain_log_prob", advantage="advantage")
    loss(data)["loss_objective"].backward()
    velocity_grads = [p.grad for p in planner.blocks.parameters() if p.grad is not None]
    assert velocity_grads and any(float(g.abs().sum()) > 0 for g in velocity_grads)
    head = actor.noise_head
    assert float(head.out.weight.grad.abs().sum()) > 0 and float(head.out.bias.grad.abs()) > 0


def test_exploration_type_picks_sampled_or_noise_free_chains(setup):
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    _, actor, td, _ = setup
    sampled = actor(td.clone())["chain"]
    assert not torch.equal(sampled[:, 0], torch.zeros_like(sampled[:, 0]))  # x_0 drawn from N(0, I)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        fixed = actor(td.clone())["chain"]
    assert torch.equal(fixed[:, 0], torch.zeros_like(fixed[:, 0]))
    assert not torch.equal(fixed, actor(td.clone())["chain"])  # sampling is back outside the context


def test_the_deterministic_sample_is_the_noise_free_plan(setup):
    planner, actor, td, keys = setup
    params = actor.module[0](td.clone())
    dist = ReinFlowChain(params["tokens"], params["mask"], params["sigma"], planner)
    chain = dist.deterministic_sample
    assert torch.equal(chain[:, 0], torch.zeros_like(chain[:, 0]))
    batch = {k: td[k] for k in keys}
    plan = planner.sample(batch, steps=4, noise=torch.zeros(5, planner.cfg.horizon, 2))
    assert torch.allclose(plan_of(planner, chain), plan, atol=1e-5)
    assert torch.equal(dist.mode, chain)


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match=r"noise bounds \(0.3, 0.1\)"):
        NoiseHead(32, 4, (0.3, 0.1))


def test_the_critic_reads_the_shared_encoder_detached(setup):
    from coopdrive.rl.actor import value_critic

    planner, _, td, keys = setup
    critic = value_critic(planner, keys)
    values = critic(td.clone())["state_value"]
    assert values.shape == (5, 1)
    values.sum().backward()
    assert all(p.grad is None for p in planner.parameters())  # the critic's loss leaves the encoder alone
    assert all(p.grad is not None for p in critic.module.mlp.parameters())


def test_dsrl_steers_the_frozen_planners_noise(setup):
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from coopdrive.rl.dsrl import dsrl_actor, plan_from_noise

    planner, _, td, keys = setup
    actor = dsrl_actor(planner, keys)
    assert not any(p.requires_grad for p in planner.parameters())
    with torch.no_grad():
        out = actor(td.clone())
    noise, lp = out["noise"], out["noise_log_prob"]
    assert noise.shape == (5, planner.cfg.horizon, 2) and lp.shape == (5,)
    batch = {k: td[k] for k in keys}
    assert torch.equal(plan_from_noise(planner, batch, noise), planner.sample(batch, steps=20, noise=noise))
    # the rollout plans from the context the noise policy encoded: the same plan as encoding again
    from coopdrive.rl.dsrl import NoiseToAction

    box = torch.full((planner.cfg.horizon, 2), 1e6)
    shared = NoiseToAction(planner, keys, -box, box)(*[td[k] for k in keys], out["tokens"], out["mask"], noise)
    torch.testing.assert_close(shared, plan_from_noise(planner, batch, noise), atol=1e-6, rtol=1e-6)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        mean = actor(td.clone())["noise"]
    assert torch.equal(mean, torch.zeros_like(mean))  # the head starts at loc 0: the planner's own mean noise
    # the log-probability is a policy over the noise only: its gradient reaches the head, not the planner
    actor.get_dist(out).log_prob(noise).sum().backward()
    head = actor.module[0].module.mlp
    assert float(head[-1].weight.grad.abs().sum()) > 0


def test_the_kl_anchor_is_zero_at_the_imitation_planner_and_grows_as_the_field_moves(setup):
    import copy

    from coopdrive.rl.actor import anchor_kl

    planner, actor, td, keys = setup
    reference = copy.deepcopy(planner).requires_grad_(False)
    with torch.no_grad():
        out = actor(td.clone())
    obs = {k: td[k] for k in keys}
    assert float(anchor_kl(actor.get_dist(out), reference, obs, out["chain"])) == 0.0
    with torch.no_grad():
        next(planner.blocks.parameters()).add_(0.05)  # RL moves the velocity field a little
    kl = anchor_kl(actor.get_dist(out), reference, obs, out["chain"])
    assert float(kl) > 0
    kl.backward()  # it pulls only the policy back: the reference takes no gradient
    assert any(p.grad is not None and float(p.grad.abs().sum()) > 0 for p in planner.blocks.parameters())
    assert all(p.grad is None for p in reference.parameters())
