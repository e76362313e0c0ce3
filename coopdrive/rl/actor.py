"""The flow planner as a stochastic policy for PPO: ReinFlow (arXiv 2505.22094).

A rectified-flow plan is an Euler chain from noise, x_{k+1} = x_k + v(x_k, t_k) / K.
ReinFlow makes each step Gaussian, x_{k+1} ~ N(x_k + v(x_k, t_k) / K, sigma_k^2), with
a noise scale sigma_k = sigma_phi(s, k) that a small head learns from the pooled
context and bounds to [sigma_min, sigma_max]. The chain is a product of Gaussians, so
its log-probability is exact (:func:`omniv2x.sampling.chain_log_prob`): the action is
the whole chain (B, K+1, H, 2), stored at rollout and re-scored teacher-forced, all K
states in one batched pass, when PPO updates.

For TorchRL, :func:`reinflow_actor` builds a ``ProbabilisticActor``: a module maps the
observation to the context tokens, their mask and sigma, and :class:`ReinFlowChain`
(a ``torch.distributions.Distribution``) samples and scores chains from them. The log
probability stored at rollout comes from the same :meth:`ReinFlowChain.log_prob` the
update calls, so before the first update the PPO ratio is exactly 1.
:attr:`ReinFlowChain.deterministic_sample` is the noise-free chain from x_0 = 0 (the
mean of every step): TorchRL's deterministic mode, without the 1000-sample average it
falls back to otherwise.

Chains live in the planner's normalised units; :func:`plan_of` turns one into the
(B, H, 2) displacements in metres the environment takes.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn
from torch.distributions import Distribution

from omniv2x.context import pool_tokens
from omniv2x.sampling import chain_log_prob, check_steps, stochastic_euler, time_grid

FINE_TUNE_STEPS = 4  # Euler steps of the stochastic chain (ReinFlow's setting; the planner samples with 20)
SIGMA_BOUNDS = (0.10, 0.24)  # per-step noise scale bounds, normalised units (ReinFlow's reported range)


class NoiseHead(nn.Module):
    """sigma_phi(s, k): pooled context (B, D) -> (B, K) noise scales in [low, high].

    Its output layer starts at zero, so every scale starts at the middle of the bounds.
    """

    def __init__(self, d_model: int, steps: int = FINE_TUNE_STEPS, bounds: tuple[float, float] = SIGMA_BOUNDS,
                 hidden: int = 64):
        super().__init__()
        low, high = bounds
        if not 0 < low < high:
            raise ValueError(f"noise bounds {bounds!r}: expected 0 < low < high")
        self.steps, self.low, self.high = check_steps(steps), float(low), float(high)
        self.inp = nn.Linear(d_model, hidden)
        self.step_embedding = nn.Parameter(torch.zeros(steps, hidden))
        self.out = nn.Linear(hidden, 1)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, pooled: torch.Tensor) -> torch.Tensor:
        h = torch.nn.functional.silu(self.inp(pooled)[:, None, :] + self.step_embedding)  # (B, K, hidden)
        return self.low + (self.high - self.low) * torch.sigmoid(self.out(h).squeeze(-1))  # (B, K)


class ChainParameters(nn.Module):
    """Observation tensors (in ``keys`` order) -> the chain distribution's parameters:
    context tokens (B, L, D), their mask (B, L) and the noise scales (B, K).

    The noise head reads the pooled context detached: it learns how much to explore,
    not how to encode.
    """

    def __init__(self, planner, head: NoiseHead, keys: Sequence[str]):
        super().__init__()
        self.planner, self.head, self.keys = planner, head, tuple(keys)

    def forward(self, *observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        ctx = self.planner.encode(dict(zip(self.keys, observation)))
        return ctx.tokens, ctx.mask, self.head(pool_tokens(ctx.tokens.detach(), ctx.mask))


class ReinFlowChain(Distribution):
    """The distribution of a noisy K-step Euler chain (B, K+1, H, 2) given the context.

    ``tokens`` (B, L, D) and ``mask`` (B, L) are the encoded context, ``sigma`` (B, K)
    the per-step noise scales; ``planner`` is the FlowPlanner whose velocity field steps
    the chain; ``scale`` divides the log-probability (1 = the exact one).
    """

    arg_constraints: dict = {}
    has_rsample = False

    def __init__(self, tokens: torch.Tensor, mask: torch.Tensor, sigma: torch.Tensor, planner, scale: float = 1.0,
                 validate_args: bool | None = None):
        self.tokens, self.mask, self.sigma, self.planner, self.scale = tokens, mask, sigma, planner, float(scale)
        self.steps = check_steps(int(sigma.shape[-1]))
        super().__init__(batch_shape=tokens.shape[:1], event_shape=(self.steps + 1, planner.cfg.horizon, 2),
                         validate_args=False if validate_args is None else validate_args)

    def _plan(self):
        return self.planner.plan_from_context(self.tokens, self.mask, reuse_kv=True)

    def _step_velocity(self, plan):
        conds = self.planner.grid_conditions(self.steps, self.tokens.device)
        return lambda x, k: self.planner.velocity(x[:, None], conds[k], plan)[:, 0]  # (B, H, 2)

    def sample(self, sample_shape: torch.Size = torch.Size()) -> torch.Tensor:
        if tuple(sample_shape):
            raise ValueError(f"ReinFlowChain samples one chain per row; sample_shape {tuple(sample_shape)} given")
        with torch.no_grad():
            plan = self._plan()
            x0 = torch.randn((self.tokens.shape[0], self.planner.cfg.horizon, 2), device=self.tokens.device)
            chain, _ = stochastic_euler(self._step_velocity(plan), x0, self.steps, self.sigma[:, :, None, None])
        return chain  # (B, K+1, H, 2)

    def velocities(self, chain: torch.Tensor) -> torch.Tensor:
        """(B, K, H, 2) the velocity field at the chain's first K states, each at its t_k,
        in one batched pass (with gradients)."""
        B, K = chain.shape[0], chain.shape[1] - 1
        return self.planner.velocity(chain[:, :-1], self.planner.condition(time_grid(K, chain.device).repeat(B)),
                                     self._plan())

    def log_prob(self, chain: torch.Tensor) -> torch.Tensor:
        """(B,) the exact log-probability of stored chains, with gradients to the velocity
        field, the context encoder and the noise head; divided by ``scale`` (see
        :func:`reinflow_actor`)."""
        plan = self._plan()

        def all_steps(x: torch.Tensor) -> torch.Tensor:  # x (B, K, H, 2), state k at t_k
            B, K = x.shape[:2]
            return self.planner.velocity(x, self.planner.condition(time_grid(K, x.device).repeat(B)), plan)

        return chain_log_prob(all_steps, chain, self.sigma[:, :, None, None]).sum(dim=1) / self.scale

    @property
    def deterministic_sample(self) -> torch.Tensor:
        """The noise-free chain from x_0 = 0: every state the mean of its step."""
        with torch.no_grad():
            step = self._step_velocity(self._plan())
            x = torch.zeros((self.tokens.shape[0], self.planner.cfg.horizon, 2), device=self.tokens.device)
            states = [x]
            for k in range(self.steps):
                x = x + step(x, k) / self.steps
                states.append(x)
        return torch.stack(states, dim=1)

    @property
    def mode(self) -> torch.Tensor:
        return self.deterministic_sample


def plan_of(planner, chain: torch.Tensor) -> torch.Tensor:
    """(B, H, 2) displacements [m] of chains (B, K+1, H, 2): the last state, denormalised."""
    return planner.normalizer.denormalize(chain[:, -1])


class ChainToAction(nn.Module):
    """Chains (B, K+1, H, 2) -> the env's action, their plans [m] clamped to the action box
    ``low``..``high`` (H, 2). The chain stays the policy's action; this is the env's view of it."""

    def __init__(self, planner, low: torch.Tensor, high: torch.Tensor):
        super().__init__()
        self.planner = planner
        self.register_buffer("low", torch.as_tensor(low, dtype=torch.float32))
        self.register_buffer("high", torch.as_tensor(high, dtype=torch.float32))

    def forward(self, chain: torch.Tensor) -> torch.Tensor:
        return torch.maximum(torch.minimum(plan_of(self.planner, chain), self.high), self.low)


def reinflow_actor(planner, observation_keys: Sequence[str], steps: int = FINE_TUNE_STEPS,
                   bounds: tuple[float, float] = SIGMA_BOUNDS, per_dimension: bool = False):
    """The planner as a TorchRL ``ProbabilisticActor`` over the tensordict entries
    ``observation_keys`` (the planner's batch keys: camera, nav, v2x, ...). Writes
    ``chain`` (B, K+1, H, 2) and ``chain_log_prob``; its noise head is ``actor.noise_head``.

    ``per_dimension`` divides the log-probability by the K x H x 2 dimensions of the
    noisy steps, as ReinFlow does, so a PPO clip reads as a per-dimension ratio; the
    ratio before an update is exactly 1 either way.

    It samples unless told otherwise: under ``set_exploration_type(DETERMINISTIC)`` it
    writes the noise-free chain (:attr:`ReinFlowChain.deterministic_sample`)."""
    from tensordict.nn import InteractionType, TensorDictModule
    from torchrl.modules import ProbabilisticActor

    head = NoiseHead(planner.cfg.d_model, steps, bounds)
    params = TensorDictModule(ChainParameters(planner, head, observation_keys), in_keys=list(observation_keys),
                              out_keys=["tokens", "mask", "sigma"])
    scale = steps * planner.cfg.horizon * 2 if per_dimension else 1
    actor = ProbabilisticActor(params, in_keys=["tokens", "mask", "sigma"], out_keys=["chain"],
                               distribution_class=ReinFlowChain,
                               distribution_kwargs={"planner": planner, "scale": scale},
                               return_log_prob=True, default_interaction_type=InteractionType.RANDOM)
    actor.noise_head = head
    return actor


def anchor_kl(dist: ReinFlowChain, reference, observation: dict, chain: torch.Tensor) -> torch.Tensor:
    """() the KL divergence from the policy's chain steps to the imitation planner's
    (``reference``, frozen), per step dimension, along the stored chains (B, K+1, H, 2).

    Each step is Gaussian with the same sigma_k under both, so its KL is exactly
    ||mu - mu_ref||^2 / (2 sigma_k^2) with mu = x_k + v(x_k, t_k) / K: the anchor pulls the
    velocity field back to the imitation one where RL has moved it, and nowhere else.
    """
    K = chain.shape[1] - 1
    with torch.no_grad():
        ctx = reference.encode(observation)
        ref = ReinFlowChain(ctx.tokens, ctx.mask, dist.sigma, reference).velocities(chain)
    gap = (dist.velocities(chain) - ref) / K  # (B, K, H, 2) difference of the step means
    return (gap.square() / (2 * dist.sigma.detach()[:, :, None, None].square())).mean()


class ValueHead(nn.Module):
    """V(s) from the pooled context: the critic.

    It shares the planner's context encoder and reads it detached (under no_grad): the
    critic's loss never moves the representation the policy plans from, and the
    encoder is trained by the policy gradient alone. A copy would double the encoder's
    parameters for a head that only needs a summary of the context.
    """

    def __init__(self, planner, keys: Sequence[str], hidden: int = 64):
        super().__init__()
        self.planner, self.keys = planner, tuple(keys)
        d = planner.cfg.d_model
        self.mlp = nn.Sequential(nn.Linear(d, hidden), nn.SiLU(), nn.Linear(hidden, hidden), nn.SiLU(),
                                 nn.Linear(hidden, 1))

    def forward(self, *observation: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            ctx = self.planner.encode(dict(zip(self.keys, observation)))
            summary = pool_tokens(ctx.tokens, ctx.mask)
        return self.mlp(summary)  # (B, 1)


def value_critic(planner, observation_keys: Sequence[str]):
    """The critic as a TorchRL ``ValueOperator`` writing ``state_value`` (B, 1)."""
    from torchrl.modules import ValueOperator

    return ValueOperator(ValueHead(planner, observation_keys), in_keys=list(observation_keys))
