"""The DSRL noise policy (arXiv 2506.15799): which starting noise the frozen planner gets.

A flow planner integrates a plan from noise x_0 ~ N(0, I). :class:`NoisePolicy` replaces
that draw by a Gaussian whose mean and bounded scale come from the pooled context of
the observation (read with the planner's own encoder, detached): RL chooses the noise,
and the planner is never changed. It starts as N(0, I), the planner's own noise, so RL
starts from the imitation policy exactly. ``coopdrive rl --preset dsrl`` trains one
(``coopdrive.rl.dsrl``); the ``omniv2x`` ego draws from it when ``params.noise_policy``
names the run (``params.noise_scale`` 1 samples it, 0 takes its mean).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import torch
from torch import nn

from omniv2x.context import pool_tokens

SCALE_BOUNDS = (0.05, 1.5)  # std of the noise policy around its mean, in N(0, I) units
WEIGHTS_FILE = "policy.safetensors"  # what coopdrive rl writes into its run folder
PREFIX = "noise_policy."  # the noise policy's weights in that file


class NoisePolicy(nn.Module):
    """Observation -> (loc, scale) of a Gaussian over x_0, each (B, H, 2).

    ``keys`` name the observation tensors ``forward`` takes, in order (the planner's
    batch keys); :meth:`parameters_of` takes a planner batch dict, and
    :meth:`parameters_from` the context the planner encoded from one.
    """

    def __init__(self, planner, keys: Sequence[str], hidden: int = 64, bounds: tuple[float, float] = SCALE_BOUNDS):
        super().__init__()
        if not bounds[0] < 1.0 < bounds[1]:
            raise ValueError(f"noise policy scale bounds {bounds}: the start, scale 1, must lie inside")
        self.planner, self.keys, self.bounds = planner, tuple(keys), bounds
        d, h = planner.cfg.d_model, planner.cfg.horizon
        self.mlp = nn.Sequential(nn.Linear(d, hidden), nn.SiLU(), nn.Linear(hidden, 4 * h))
        nn.init.zeros_(self.mlp[-1].weight)
        # it starts as the planner's own noise, N(0, I): loc 0 and scale exactly 1
        low, high = bounds
        start = math.log((1.0 - low) / (high - 1.0))  # sigmoid(start) puts the scale at 1
        with torch.no_grad():
            self.mlp[-1].bias.view(h, 4)[:, :2] = 0.0
            self.mlp[-1].bias.view(h, 4)[:, 2:] = start

    def forward(self, *observation: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """(loc, scale, tokens, mask): the noise distribution and the encoded context it was
        read from, so a plan from the chosen noise need not encode the batch again."""
        with torch.no_grad():
            ctx = self.planner.encode(dict(zip(self.keys, observation)))
        return (*self.parameters_from(ctx), ctx.tokens, ctx.mask)

    def parameters_of(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        """(loc, scale) for a planner batch."""
        with torch.no_grad():
            ctx = self.planner.encode(batch)
        return self.parameters_from(ctx)

    def parameters_from(self, ctx) -> tuple[torch.Tensor, torch.Tensor]:
        """(loc, scale) for an encoded context (``planner.encode(batch)``), read detached."""
        out = self.mlp(pool_tokens(ctx.tokens.detach(), ctx.mask)).view(-1, self.planner.cfg.horizon, 4)
        low, high = self.bounds
        scale = low + (high - low) * torch.sigmoid(out[..., 2:])
        return out[..., :2], scale


def load_noise_policy(run: str | Path, planner) -> NoisePolicy:
    """The noise policy a ``coopdrive rl --preset dsrl`` run folder holds, over ``planner``."""
    from safetensors.torch import load_file

    from coopdrive.config import ConfigError

    file = Path(run).expanduser() / WEIGHTS_FILE
    if not file.is_file():
        raise ConfigError(f"omniv2x ego: params.noise_policy={str(run)!r} holds no {WEIGHTS_FILE} "
                          f"(give the folder of a coopdrive rl --preset dsrl run)")
    weights = {k[len(PREFIX):]: v for k, v in load_file(file).items() if k.startswith(PREFIX)}
    if not weights:
        raise ConfigError(f"omniv2x ego: {file} has no noise policy (it is not a dsrl run's)")
    policy = NoisePolicy(planner, ())
    policy.mlp.load_state_dict(weights)
    return policy.eval()
