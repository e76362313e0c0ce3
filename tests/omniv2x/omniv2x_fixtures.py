"""Shared helpers for the omniv2x tests: tiny configs and synthetic batches."""

from __future__ import annotations

import dataclasses

import torch

import omniv2x

torch.set_num_threads(1)  # the machine's cores are shared; keep the suite light


def tiny_config(**overrides) -> omniv2x.PlannerConfig:
    """A few-thousand-parameter planner that runs every code path quickly."""
    base = omniv2x.PlannerConfig(d_model=32, n_blocks=2, n_heads=2, feature_dim=16,
                                 backbone_channels=(4, 8), image_height=32, image_width=64,
                                 patch_size=16, infra_layers=1, infra_heads=2, lane_points=4,
                                 train_time_steps=100, sample_steps=5)
    return dataclasses.replace(base, **overrides)


def make_batch(cfg: omniv2x.PlannerConfig, B: int = 3, seed: int = 0, camera: str = "images",
               v2x: bool = True, lanes: bool = False, disp: bool = True,
               n_objects: int | None = None) -> dict:
    """A random batch following the contract in omniv2x/context.py."""
    g = torch.Generator().manual_seed(seed)
    batch: dict = {"nav": torch.randint(0, 3, (B,), generator=g)}
    if camera == "images":
        batch["camera"] = torch.randint(0, 256, (B, cfg.num_frames, 3, cfg.image_height,
                                                 cfg.image_width), dtype=torch.uint8, generator=g)
    elif camera == "features":
        batch["camera_features"] = torch.randn(B, cfg.num_frames, cfg.patches_per_frame,
                                               cfg.feature_dim, generator=g)
    if v2x:
        M = cfg.max_objects if n_objects is None else n_objects
        objects = torch.randn(B, M, 13, generator=g) * 10.0
        objects[..., 6:8] = torch.nn.functional.normalize(objects[..., 6:8], dim=-1)
        objects[..., 10:] = torch.eye(3)[torch.randint(0, 3, (B, M), generator=g)]
        batch["v2x"] = objects
        mask = torch.rand(B, M, generator=g) < 0.6
        mask[:, 0] = True
        batch["v2x_mask"] = mask
    if lanes:
        batch["map"] = torch.randn(B, cfg.max_lanes, cfg.lane_points, 2, generator=g) * 20.0
        mask = torch.rand(B, cfg.max_lanes, generator=g) < 0.5
        mask[:, 0] = True
        batch["map_mask"] = mask
    if disp:
        batch["disp"] = torch.randn(B, cfg.horizon, 2, generator=g) + torch.tensor([4.0, 0.0])
    return batch


@torch.no_grad()
def randomize(model: torch.nn.Module, scale: float = 0.2, seed: int = 0) -> torch.nn.Module:
    """Perturb every trainable weight: at initialisation the flow planner's zero gates make
    its output ignore the context, which would make context tests vacuous."""
    g = torch.Generator().manual_seed(seed)
    for p in model.parameters():
        if p.requires_grad:
            p.add_(torch.randn(p.shape, generator=g) * scale)
    return model


def gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)
