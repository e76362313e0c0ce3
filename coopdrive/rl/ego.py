"""The ego's PPO agent: the OmniV2X planner as a ReinFlow chain, or its DSRL noise policy.

:class:`EgoAgent` holds what one ``coopdrive rl`` run of the ego trains: the actor the
loss scores (:func:`~coopdrive.rl.actor.reinflow_actor` or
:func:`~coopdrive.rl.dsrl.dsrl_actor`), the rollout policy (the actor, then the module
that turns its action into the env's plan), the critic on the pooled context, the
``ClipPPOLoss`` with explicit keys, the KL anchor and the Adam optimiser with one
learning rate per part. :class:`~coopdrive.rl.rsu.RsuAgent` is the RSU's counterpart.
"""

from __future__ import annotations

import copy

import torch

from coopdrive.rl.config import RLPreset


class EgoAgent:
    """The ego's modules: the actor (for the loss), the rollout policy (actor then
    action), the critic, the loss and the optimiser."""

    def __init__(self, preset: RLPreset, planner, action_low, action_high):
        from tensordict.nn import TensorDictModule, TensorDictSequential
        from torchrl.objectives import ClipPPOLoss

        from coopdrive.rl.actor import ChainToAction, reinflow_actor, value_critic
        from coopdrive.rl.dsrl import NoiseToAction, dsrl_actor
        from coopdrive.rl.env import planner_keys

        self.preset, self.planner, self.keys = preset, planner, planner_keys(planner)
        ppo, chain = preset.ppo, preset.chain
        self.reference = None
        if preset.method == "reinflow":
            if ppo.kl_coef > 0:
                self.reference = copy.deepcopy(planner).eval().requires_grad_(False)
            self.actor = reinflow_actor(planner, self.keys, chain.steps, (chain.sigma_min, chain.sigma_max),
                                        per_dimension=True)
            self.action_key = "chain"
            to_action = TensorDictModule(ChainToAction(planner, action_low, action_high), in_keys=["chain"],
                                         out_keys=["action"])
            groups = [(planner.parameters(), ppo.actor_lr), (self.actor.noise_head.parameters(), ppo.noise_lr)]
        else:
            self.actor = dsrl_actor(planner, self.keys)
            self.action_key = "noise"
            to_action = TensorDictModule(NoiseToAction(planner, self.keys, action_low, action_high, chain.steps),
                                         in_keys=[*self.keys, "tokens", "mask", "noise"], out_keys=["action"])
            groups = [(self.actor.module[0].module.mlp.parameters(), ppo.actor_lr)]
        self.policy = TensorDictSequential(self.actor, to_action)
        self.critic = value_critic(planner, self.keys)
        groups.append((self.critic.module.mlp.parameters(), ppo.critic_lr))
        entropy = preset.method == "dsrl" and ppo.entropy_coef > 0
        self.loss = ClipPPOLoss(self.actor, self.critic, clip_epsilon=ppo.clip_epsilon, entropy_bonus=entropy,
                                entropy_coeff=ppo.entropy_coef if entropy else None, critic_coeff=ppo.critic_coef,
                                normalize_advantage=True)
        self.loss.set_keys(action=self.action_key, sample_log_prob=f"{self.action_key}_log_prob",
                           value="state_value", advantage="advantage", value_target="value_target")
        self.optimizer = torch.optim.Adam([{"params": [p for p in ps if p.requires_grad], "lr": lr}
                                           for ps, lr in groups])

    def anchor(self, mb) -> torch.Tensor | None:
        """The KL anchor of a minibatch, per dimension, or None when ``kl_coef`` is 0:
        ReinFlow's to the imitation planner along the stored chains; DSRL's to the
        planner's own noise N(0, I), so the chosen noise stays where the planner was trained."""
        if self.preset.ppo.kl_coef <= 0:
            return None
        from coopdrive.rl.actor import anchor_kl

        dist = self.actor.get_dist(mb)
        if self.reference is not None:
            return anchor_kl(dist, self.reference, {k: mb[k] for k in self.keys}, mb[self.action_key])
        prior = torch.distributions.Normal(torch.zeros_like(dist.base_dist.loc), torch.ones_like(dist.base_dist.scale))
        return torch.distributions.kl_divergence(dist.base_dist, prior).mean()

    def trained_modules(self) -> dict[str, torch.nn.Module]:
        """The modules RL changes, by name (what policy.safetensors and state/ hold)."""
        out = {"critic": self.critic.module.mlp}
        if self.preset.method == "reinflow":
            out["planner"] = self.planner
            out["noise_head"] = self.actor.noise_head
        else:
            out["noise_policy"] = self.actor.module[0].module.mlp
        return out


def action_box() -> tuple[torch.Tensor, torch.Tensor]:
    """The ego action space's bounds, (H, 2) each."""
    from coopdrive.conventions import PLAN_STEPS
    from coopdrive.environment.parallel import ACTION_HIGH, ACTION_LOW

    return (torch.as_tensor(ACTION_LOW, dtype=torch.float32).expand(PLAN_STEPS, 2),
            torch.as_tensor(ACTION_HIGH, dtype=torch.float32).expand(PLAN_STEPS, 2))
