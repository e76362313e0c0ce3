"""ODE integration of a rectified flow, deterministic and stochastic.

Time convention (the one in this codebase): t = 0 is noise, t = 1 is data;
x_t = t x_1 + (1 - t) x_0 and the velocity field points from noise to data, v = x_1 - x_0.
With K Euler steps the grid is t_k = k / K, k = 0..K-1, and x_{k+1} = x_k + v(x_k, t_k) / K.

Stochastic variant (ReinFlow-style, for RL): each Euler step adds Gaussian noise,
x_{k+1} ~ N(mu_k, sigma_k^2), mu_k = x_k + v(x_k, t_k) / K, with x_0 ~ N(0, I). The chain is a
product of Gaussians, so its log-probability is exact:

    log p(chain) = log N(x_0; 0, I) + sum_k log N(x_{k+1}; mu_k, sigma_k^2)

`chain_log_prob` re-scores a stored chain in one batched pass (all K states at once).
The noise std is the caller's choice: a float, a 1-D (K,) per-step schedule, or a 4-D
tensor broadcastable to (B, K, H, 2) (e.g. a learned sigma_phi(s, k) from the RL issue). We
choose no default schedule here; the RL notes report sigma in [0.10, 0.24] with K = 4.
All chain values are in the planner's normalised displacement units.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import torch

# step_velocity(x (B, H, 2), k) -> v(x, t_k) (B, H, 2) at grid step k of `steps`.
StepVelocity = Callable[[torch.Tensor, int], torch.Tensor]
# chain_velocity(x (B, K, H, 2)) -> (B, K, H, 2), state k evaluated at t_k.
ChainVelocity = Callable[[torch.Tensor], torch.Tensor]

LOG_2PI = math.log(2.0 * math.pi)


class StochasticPlan(NamedTuple):
    disp: torch.Tensor  # (B, H, 2) metres, the chain's last state denormalised
    chain: torch.Tensor  # (B, K+1, H, 2) normalised states x_0 .. x_K
    log_prob: torch.Tensor  # (B,) exact log-probability of the chain
    step_log_prob: torch.Tensor  # (B, K+1): [log N(x_0; 0, I), log N(x_1; mu_0, s_0), ...]


def check_steps(steps: int) -> int:
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
        raise ValueError(f"steps must be a positive int, got {steps!r}")
    return steps


def time_grid(steps: int, device: torch.device | None = None) -> torch.Tensor:
    """t_k = k / steps for k = 0..steps-1: (K,)."""
    check_steps(steps)
    return torch.arange(steps, device=device, dtype=torch.float32) / steps  # (K,)


def interpolate(x0: torch.Tensor, x1: torch.Tensor,
                t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Training pair: x_t = t x_1 + (1 - t) x_0 and the target velocity x_1 - x_0.

    x0, x1: (B, H, 2); t: (B,).
    """
    tt = t[:, None, None]  # (B, 1, 1)
    return tt * x1 + (1.0 - tt) * x0, x1 - x0  # (B, H, 2) each


def euler(velocity: StepVelocity, x0: torch.Tensor, steps: int) -> torch.Tensor:
    """Integrate from x0 (B, H, 2) at t = 0 to t = 1 with `steps` Euler steps."""
    check_steps(steps)
    x = x0
    for k in range(steps):
        x = torch.add(x, velocity(x, k), alpha=1.0 / steps)  # (B, H, 2)
    return x


def noise_std_tensor(noise_std: float | torch.Tensor, B: int, steps: int, H: int,
                     ref: torch.Tensor) -> torch.Tensor:
    """Any accepted noise_std -> a tensor broadcastable to (B, K, H, 2), checked > 0."""
    std = torch.as_tensor(noise_std, dtype=ref.dtype, device=ref.device)
    if std.ndim == 1:  # a per-step schedule
        if std.shape[0] != steps:
            raise ValueError(f"a 1-D noise_std is a per-step schedule and needs {steps} "
                             f"entries, got {std.shape[0]}")
        std = std.view(1, steps, 1, 1)  # (1, K, 1, 1)
    try:
        torch.broadcast_shapes(std.shape, (B, steps, H, 2))
    except RuntimeError:
        raise ValueError(f"noise_std of shape {tuple(std.shape)} is neither a float, a "
                         f"({steps},) schedule, nor broadcastable to {(B, steps, H, 2)}") from None
    if not bool((std > 0).all()):
        raise ValueError(f"noise_std must be > 0, got min {float(std.min())}")
    return std


def gaussian_log_prob(x: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """log N(x; mean, diag std^2) summed over the last two dims (H, 2)."""
    z = (x - mean) / std
    return (-0.5 * z ** 2 - torch.log(std) - 0.5 * LOG_2PI).sum(dim=(-2, -1))


def stochastic_euler(velocity: StepVelocity, x0: torch.Tensor, steps: int,
                     noise_std: float | torch.Tensor,
                     generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Noisy Euler chain from x0 (B, H, 2) -> chain (B, K+1, H, 2), step_log_prob (B, K+1)."""
    B, H, _ = x0.shape
    check_steps(steps)
    std = noise_std_tensor(noise_std, B, steps, H, x0).expand(B, steps, H, 2)  # (B, K, H, 2)
    states = [x0]
    log_probs = [gaussian_log_prob(x0, torch.zeros_like(x0), torch.ones_like(x0))]  # (B,)
    x = x0
    for k in range(steps):
        mean = torch.add(x, velocity(x, k), alpha=1.0 / steps)  # (B, H, 2)
        eps = torch.randn(x.shape, generator=generator, device=x.device, dtype=x.dtype)
        x = mean + std[:, k] * eps  # (B, H, 2)
        states.append(x)
        log_probs.append(gaussian_log_prob(x, mean, std[:, k]))  # (B,)
    return torch.stack(states, dim=1), torch.stack(log_probs, dim=1)  # (B, K+1, H, 2), (B, K+1)


def chain_log_prob(velocity: ChainVelocity, chain: torch.Tensor,
                   noise_std: float | torch.Tensor) -> torch.Tensor:
    """Teacher-forced re-scoring of a stored chain (B, K+1, H, 2) -> (B, K+1) step log-probs.

    One velocity call evaluates all K states (S = K states per context), so gradients of
    the log-probability with respect to the planner's weights come from one batched pass.
    """
    if chain.ndim != 4 or chain.shape[1] < 2 or chain.shape[3] != 2:
        raise ValueError(f"chain must be (B, K+1, H, 2) with K >= 1, got {tuple(chain.shape)}")
    B, K1, H, _ = chain.shape
    steps = K1 - 1
    std = noise_std_tensor(noise_std, B, steps, H, chain)  # broadcastable to (B, K, H, 2)
    x = chain[:, :-1]  # (B, K, H, 2)
    mean = x + velocity(x) / steps  # (B, K, H, 2)
    prior = gaussian_log_prob(chain[:, 0], torch.zeros_like(chain[:, 0]),
                              torch.ones_like(chain[:, 0]))  # (B,)
    steps_lp = gaussian_log_prob(chain[:, 1:], mean, std.expand(B, steps, H, 2))  # (B, K)
    return torch.cat([prior[:, None], steps_lp], dim=1)  # (B, K+1)
