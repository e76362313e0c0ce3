"""The DSRL baseline (arXiv 2506.15799): RL steers the frozen planner's initial noise.

The actor is an ordinary Gaussian policy over x_0 (B, H, 2), the noise the planner's
deterministic Euler integration starts from; the planner itself is frozen, so RL can
never damage the imitation policy, and can only reach plans the planner already makes
from some noise. :func:`dsrl_actor` builds it as a TorchRL ``ProbabilisticActor``
(:class:`~coopdrive.policies.noise_policy.NoisePolicy`: loc and a bounded scale from
the pooled context, the context encoder read detached);
:func:`plan_from_noise` turns an action into the (B, H, 2) displacements [m] the
environment takes (:class:`NoiseToAction` is the same as a module).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn
from torch.distributions import Independent, Normal

from coopdrive.policies.noise_policy import NoisePolicy
from omniv2x.context import Context

SAMPLE_STEPS = 20  # the frozen planner plans with its imitation-time Euler steps


class IndependentNormal(Independent):
    """A diagonal Gaussian over (B, H, 2) with one log-probability per row; its
    deterministic sample is the mean."""

    def __init__(self, loc: torch.Tensor, scale: torch.Tensor):
        super().__init__(Normal(loc, scale), 2)

    @property
    def deterministic_sample(self) -> torch.Tensor:
        return self.mean


def dsrl_actor(planner, observation_keys: Sequence[str]):
    """A ``ProbabilisticActor`` writing ``noise`` = x_0 (B, H, 2) and ``noise_log_prob``,
    and the encoded context (``tokens``, ``mask``) :class:`NoiseToAction` plans from; the
    planner's parameters are frozen (``requires_grad = False``)."""
    from tensordict.nn import InteractionType, TensorDictModule
    from torchrl.modules import ProbabilisticActor

    for p in planner.parameters():
        p.requires_grad_(False)
    params = TensorDictModule(NoisePolicy(planner, observation_keys), in_keys=list(observation_keys),
                              out_keys=["loc", "scale", "tokens", "mask"])
    return ProbabilisticActor(params, in_keys=["loc", "scale"], out_keys=["noise"],
                              distribution_class=IndependentNormal, return_log_prob=True,
                              default_interaction_type=InteractionType.RANDOM)


def plan_from_noise(planner, batch: dict, noise: torch.Tensor, steps: int = SAMPLE_STEPS,
                    context: Context | None = None) -> torch.Tensor:
    """(B, H, 2) displacements [m]: the frozen planner integrated from ``noise`` (B, H, 2);
    ``context``: ``planner.encode(batch)`` when already computed."""
    return planner.sample(batch, steps=steps, noise=noise, context=context)


class NoiseToAction(nn.Module):
    """(observation, its encoded tokens and mask, noise) -> the env's action: the frozen
    planner's plan from that noise with ``steps`` Euler steps, from the context the noise
    policy already encoded, clamped to the action box ``low``..``high`` (H, 2)."""

    def __init__(self, planner, keys: Sequence[str], low: torch.Tensor, high: torch.Tensor,
                 steps: int = SAMPLE_STEPS):
        super().__init__()
        self.planner, self.keys, self.steps = planner, tuple(keys), int(steps)
        self.register_buffer("low", torch.as_tensor(low, dtype=torch.float32))
        self.register_buffer("high", torch.as_tensor(high, dtype=torch.float32))

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        *observation, tokens, mask, noise = inputs
        with torch.no_grad():
            plan = plan_from_noise(self.planner, dict(zip(self.keys, observation)), noise, self.steps,
                                   Context(tokens, mask, None))
        return torch.maximum(torch.minimum(plan, self.high), self.low)
