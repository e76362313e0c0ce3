"""The default frozen visual backbone: a small convolutional patch encoder.

Departure: the paper uses a frozen DINOv3-ViT-B/16. This project cannot ship or download
those weights, so its default backbone is a small conv net whose weights are drawn from
a fixed seed (`PlannerConfig.backbone_seed`) and never trained. Random convolutional
features are a fixed, dataset-independent feature space (the property the paper wants
from freezing), though far weaker than DINOv3's; they suit the simulator's rendered
camera. The weights are not trained and not shipped as a file: they are regenerated
from the seed at build time and, like every weight, saved in checkpoints, so a
checkpoint reloads bit for bit.

Any module with the same contract can replace it (`build_planner(..., backbone=m)`; it
is frozen in place): input (N, 3, H, W) uint8 images, output (N, P, F) patch features.
Real-camera features (e.g. DINOv3 computed offline) skip the backbone entirely via the
batch key `camera_features`.
"""

from __future__ import annotations

import math

import torch
from torch import nn


class ConvPatchEncoder(nn.Module):
    """(N, 3, H, W) uint8 -> (N, P, F) with P = (H / patch) * (W / patch).

    Stages: a patchifying stem conv (kernel = stride = patch / 2**(len(channels) - 1)) to
    channels[0], then one 3x3 stride-2 conv per further entry of `channels`, each followed
    by ReLU, then a 1x1 conv to `feature_dim` (no activation).
    Weights: He-normal from `torch.Generator().manual_seed(seed)`, biases zero.
    """

    def __init__(self, channels: tuple[int, ...], feature_dim: int, patch_size: int,
                 seed: int) -> None:
        super().__init__()
        stem = patch_size // 2 ** (len(channels) - 1)
        layers: list[nn.Module] = [nn.Conv2d(3, channels[0], kernel_size=stem, stride=stem),
                                   nn.ReLU()]
        for c_in, c_out in zip(channels[:-1], channels[1:], strict=True):
            layers += [nn.Conv2d(c_in, c_out, kernel_size=3, stride=2, padding=1), nn.ReLU()]
        layers.append(nn.Conv2d(channels[-1], feature_dim, kernel_size=1))
        self.net = nn.Sequential(*layers)
        self.reset_parameters(seed)

    @torch.no_grad()
    def reset_parameters(self, seed: int) -> None:
        generator = torch.Generator().manual_seed(seed)
        for module in self.net:
            if isinstance(module, nn.Conv2d):
                fan_in = module.in_channels * module.kernel_size[0] * module.kernel_size[1]
                weight = torch.randn(module.weight.shape, generator=generator)
                module.weight.copy_(weight * math.sqrt(2.0 / fan_in))
                module.bias.zero_()

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x = images.float().div(127.5).sub_(1.0)  # (N, 3, H, W) in [-1, 1]; a new tensor
        features = self.net(x)  # (N, F, H/patch, W/patch)
        return features.flatten(2).transpose(1, 2)  # (N, P, F)
