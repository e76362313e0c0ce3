"""The parts of one PPO iteration on a tiny planner and a constructed rollout: GAE stops
at a termination and bootstraps through a time-out; the episode statistics read the
steps that ended; an update moves the planner and the noise head and keeps sigma in its
bounds; a NaN reward stops the run with an error that names the loss."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "omniv2x"))
from omniv2x_fixtures import make_batch, randomize, tiny_config  # noqa: E402

import omniv2x  # noqa: E402
from coopdrive.rl.config import load_rl_preset  # noqa: E402
from coopdrive.rl.ego import EgoAgent, action_box  # noqa: E402
from coopdrive.rl.ppo import advantages, episode_stats, rollout_buffer, update  # noqa: E402

N, T = 2, 4


def _agent(preset_name: str = "reinflow", **ppo) -> EgoAgent:
    torch.manual_seed(0)
    cfg = tiny_config()
    planner = randomize(omniv2x.build_planner(cfg)).train()
    planner.fit_normalizer(make_batch(cfg, B=64, seed=9)["disp"])
    sets = [f"ppo.{k}={v}" for k, v in {"minibatch": 4, "epochs": 2, **ppo}.items()]
    preset = load_rl_preset(preset_name, [*sets, f"env.num_envs={N}", f"env.rollout_steps={T}"])
    return EgoAgent(preset, planner, *action_box())


def _rollout(agent: EgoAgent, reward: torch.Tensor | None = None):
    """A [N, T] rollout of the agent's policy on random observations, world 0 terminating
    at step 1 and world 1 timing out at its last step."""
    from tensordict import TensorDict

    obs = make_batch(agent.planner.cfg, B=N * T, seed=1, disp=False)
    nxt = make_batch(agent.planner.cfg, B=N * T, seed=2, disp=False)
    with torch.no_grad():
        td = agent.policy(TensorDict(obs, batch_size=[N * T])).reshape(N, T)
    terminated = torch.zeros(N, T, 1, dtype=torch.bool)
    truncated = torch.zeros(N, T, 1, dtype=torch.bool)
    terminated[0, 1], truncated[1, T - 1] = True, True
    g = torch.Generator().manual_seed(3)
    td["next"] = TensorDict({**{k: v.reshape(N, T, *v.shape[1:]) for k, v in nxt.items()},
                             "reward": torch.randn(N, T, 1, generator=g) if reward is None else reward,
                             "terminated": terminated, "truncated": truncated, "done": terminated | truncated,
                             "episode_reward": torch.arange(N * T, dtype=torch.float32).reshape(N, T, 1),
                             "crashed": terminated.squeeze(-1).float(),
                             "progress_m": torch.full((N, T), 30.0), "route_length_m": torch.full((N, T), 120.0)},
                            batch_size=[N, T])
    return td


def test_gae_stops_at_a_termination_and_bootstraps_through_a_time_out():
    agent = _agent()
    batch = _rollout(agent)
    advantages(agent, batch)
    gamma, lam = agent.preset.ppo.gamma, agent.preset.ppo.gae_lambda
    v, r = batch["state_value"][..., 0], batch["next", "reward"][..., 0]
    with torch.no_grad():
        v_next = agent.critic(batch["next"].reshape(-1).select(*agent.keys).clone())["state_value"].reshape(N, T)
    # world 0 terminated at step 1: its advantage there is r - V(s), no bootstrap
    torch.testing.assert_close(batch["advantage"][0, 1, 0], r[0, 1] - v[0, 1])
    # world 1 timed out at its last step: bootstrapped from the next state's value
    torch.testing.assert_close(batch["advantage"][1, T - 1, 0], r[1, T - 1] + gamma * v_next[1, T - 1] - v[1, T - 1])
    # and the step before folds that in with gamma * lambda
    delta = r[1, T - 2] + gamma * v_next[1, T - 2] - v[1, T - 2]
    torch.testing.assert_close(batch["advantage"][1, T - 2, 0], delta + gamma * lam * batch["advantage"][1, T - 1, 0])
    torch.testing.assert_close(batch["value_target"], batch["advantage"] + batch["state_value"])


def test_episode_statistics_read_the_steps_that_ended():
    stats = episode_stats(_rollout(_agent()))
    assert stats["return"] == [1.0, 7.0]  # the running return at world 0 step 1 and world 1 step T-1
    assert stats["collision"] == [1.0, 0.0] and stats["route_completion"] == pytest.approx([0.25, 0.25])


def test_an_update_moves_the_planner_and_the_noise_head():
    agent = _agent()
    batch = _rollout(agent)
    advantages(agent, batch)
    before = {k: v.clone() for k, v in agent.planner.state_dict().items()}
    head = [p.clone() for p in agent.actor.noise_head.parameters()]
    losses = update(agent, batch, rollout_buffer(agent.preset), torch.Generator().manual_seed(0))
    assert {"loss_objective", "loss_critic", "clip_fraction", "kl_anchor", "grad_norm"} <= set(losses)
    assert all(torch.isfinite(torch.tensor(v)) for v in losses.values())
    assert any(not torch.equal(before[k], v) for k, v in agent.planner.state_dict().items())
    assert any(not torch.equal(a, b) for a, b in zip(head, agent.actor.noise_head.parameters()))
    with torch.no_grad():
        sigma = agent.policy(batch[:, 0].clone().exclude("next"))["sigma"]
    assert float(sigma.min()) >= 0.10 and float(sigma.max()) <= 0.24


def test_a_nan_reward_stops_the_update_with_an_error_naming_the_loss():
    agent = _agent()
    batch = _rollout(agent, reward=torch.full((N, T, 1), float("nan")))
    advantages(agent, batch)
    before = {k: v.clone() for k, v in agent.planner.state_dict().items()}
    with pytest.raises(ValueError, match="the PPO loss is nan .*loss_objective="):
        update(agent, batch, rollout_buffer(agent.preset), torch.Generator().manual_seed(0))
    assert all(torch.equal(before[k], v) for k, v in agent.planner.state_dict().items())  # no step was taken


def test_the_dsrl_anchor_is_zero_at_the_planners_own_noise_and_grows_as_the_policy_moves():
    agent = _agent("dsrl")
    batch = _rollout(agent).reshape(-1)
    assert abs(float(agent.anchor(batch).detach())) < 1e-6  # the noise policy starts as N(0, I)
    with torch.no_grad():
        agent.actor.module[0].module.mlp[-1].bias.add_(0.3)
    kl = agent.anchor(batch)
    assert float(kl.detach()) > 1e-3
    kl.backward()
    assert float(agent.actor.module[0].module.mlp[-1].bias.grad.abs().sum()) > 0
