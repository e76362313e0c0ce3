"""Generation targets: step-wise displacements, their normalisation, waypoint conversion.

The planner generates step-wise displacements d_k = w_k - w_{k-1} (w_0 = the ego
origin), never absolute waypoints: the paper (Sec. III-B) found absolute targets overfit
to specific intersections (57 % worse L2). Waypoints are the cumulative sum.

Normalisation: each (step, axis) entry is standardised with a mean and std fitted on
training targets. The statistics are buffers of the model, so they are saved in the
checkpoint's safetensors file (and echoed in its JSON for humans).
"""

from __future__ import annotations

import torch
from torch import nn


def displacements_to_waypoints(disp: torch.Tensor) -> torch.Tensor:
    """(..., H, 2) step-wise displacements -> (..., H, 2) waypoints relative to the origin."""
    return torch.cumsum(disp, dim=-2)  # (..., H, 2)


def waypoints_to_displacements(waypoints: torch.Tensor) -> torch.Tensor:
    """(..., H, 2) waypoints relative to the origin -> (..., H, 2) step-wise displacements."""
    origin = torch.zeros_like(waypoints[..., :1, :])  # (..., 1, 2)
    return torch.diff(waypoints, dim=-2, prepend=origin)  # (..., H, 2)


class DisplacementNormalizer(nn.Module):
    """Per-(step, axis) standardisation of displacements; stats are checkpointed buffers.

    Before `fit` the statistics are the identity (mean 0 m, std 1 m); `fitted` tells the
    two apart.
    """

    def __init__(self, horizon: int, min_std: float) -> None:
        super().__init__()
        self.min_std = min_std  # m
        self.register_buffer("mean", torch.zeros(horizon, 2))  # (H, 2) m
        self.register_buffer("std", torch.ones(horizon, 2))  # (H, 2) m

    @property
    def fitted(self) -> bool:
        """False while the statistics are still the identity (mean 0 m, std 1 m everywhere).

        Read from the buffers rather than kept as a flag, so a checkpoint saved before this
        property existed answers the same; fitted statistics of real driving are never
        exactly the identity (the forward displacement alone has a non-zero mean).
        """
        return not (bool((self.mean == 0).all()) and bool((self.std == 1).all()))

    @torch.no_grad()
    def fit(self, disp: torch.Tensor) -> None:
        """Set the statistics from training targets `disp` (N, H, 2) in metres."""
        if disp.ndim != 3 or disp.shape[1:] != self.mean.shape:
            raise ValueError(f"fit expects (N, {self.mean.shape[0]}, 2) displacements, "
                             f"got {tuple(disp.shape)}")
        if not torch.isfinite(disp).all():
            raise ValueError("fit: displacements contain NaN or inf")
        disp = disp.to(self.mean)
        self.mean.copy_(disp.mean(dim=0))  # (H, 2)
        std = disp.std(dim=0, unbiased=False) if disp.shape[0] > 1 else torch.zeros_like(self.std)
        self.std.copy_(std.clamp_min(self.min_std))  # (H, 2)

    def normalize(self, disp: torch.Tensor) -> torch.Tensor:
        return (disp - self.mean) / self.std  # (B, H, 2)

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std + self.mean  # (B, H, 2)
