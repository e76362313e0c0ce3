"""What every planner kind shares, the kind registry, and `build_planner`.

A planner is a model with (LeRobot-style split: a thin gym policy wraps it elsewhere):

    loss(batch, generator=None) -> {"loss": total, ...parts}   scalars; backprop "loss"
    sample(batch, steps=None, generator=None) -> (B, H, 2)      displacements, metres
    sample_waypoints(batch, ...) -> (B, H, 2)                   their cumulative sum

The batch contract is documented where it is consumed: omniv2x/context.py.
Kinds register themselves by decorator: `flow` (flow.py), `ar` (ar.py).
"""

from __future__ import annotations

import abc
import dataclasses
from typing import Callable

import torch
from torch import nn

from .config import PlannerConfig, get_preset
from .context import Context, ContextEncoder
from .targets import DisplacementNormalizer, displacements_to_waypoints

KINDS: dict[str, type["PlannerBase"]] = {}


def register_kind(name: str) -> Callable[[type], type]:
    def wrap(cls: type) -> type:
        if name in KINDS:
            raise ValueError(f"planner kind {name!r} is already registered")
        cls.kind = name
        KINDS[name] = cls
        return cls
    return wrap


class PlannerBase(nn.Module, abc.ABC):
    kind: str = ""

    def __init__(self, cfg: PlannerConfig, backbone: nn.Module | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        self.context = ContextEncoder(cfg, backbone)
        self.normalizer = DisplacementNormalizer(cfg.horizon, cfg.min_disp_std)

    def fit_normalizer(self, disp: torch.Tensor) -> None:
        """Fit the displacement statistics on training targets (N, H, 2), metres."""
        self.normalizer.fit(disp)

    @property
    def normalizer_fitted(self) -> bool:
        """Whether `fit_normalizer` (or a loaded checkpoint) has set the target statistics."""
        return self.normalizer.fitted

    def encode(self, batch: dict) -> Context:
        return self.context(batch)

    def aux_losses(self, context: Context, batch: dict) -> dict[str, torch.Tensor]:
        """Training-only auxiliary losses (the map reconstruction head), already weighted."""
        map_loss = self.context.map_loss(context, batch)
        if map_loss is None:
            return {}
        return {"map_recon": map_loss * self.cfg.map_recon_weight}

    def target(self, batch: dict) -> torch.Tensor:
        if "disp" not in batch:
            raise ValueError("planner batch: loss needs the target 'disp' (B, H, 2)")
        return self.normalizer.normalize(batch["disp"].float())  # (B, H, 2)

    @abc.abstractmethod
    def loss(self, batch: dict, generator: torch.Generator | None = None) -> dict:
        """{"loss": total, ...parts}: scalars; backpropagate "loss"."""

    @abc.abstractmethod
    def sample(self, batch: dict, steps: int | None = None,
               generator: torch.Generator | None = None) -> torch.Tensor:
        """(B, H, 2) step-wise displacements in metres, ego frame."""

    def sample_waypoints(self, batch: dict, steps: int | None = None,
                         generator: torch.Generator | None = None) -> torch.Tensor:
        disp = self.sample(batch, steps=steps, generator=generator)  # (B, H, 2)
        return displacements_to_waypoints(disp)  # (B, H, 2)

    def num_parameters(self, trainable_only: bool = True) -> int:
        return sum(p.numel() for p in self.parameters()
                   if p.requires_grad or not trainable_only)


def resolve_config(preset_or_config: str | PlannerConfig | dict, **overrides) -> PlannerConfig:
    if isinstance(preset_or_config, str):
        cfg = get_preset(preset_or_config)
    elif isinstance(preset_or_config, PlannerConfig):
        cfg = preset_or_config
    elif isinstance(preset_or_config, dict):
        cfg = PlannerConfig.from_dict(preset_or_config)
    else:
        raise TypeError(f"expected a preset name, PlannerConfig or dict, "
                        f"got {type(preset_or_config).__name__}")
    if overrides:
        known = {f.name for f in dataclasses.fields(PlannerConfig)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ValueError(f"unknown config overrides {unknown}; known keys are {sorted(known)}")
        cfg = dataclasses.replace(cfg, **overrides)
    return cfg


def build_planner(preset_or_config: str | PlannerConfig | dict = "small", kind: str = "flow",
                  backbone: nn.Module | None = None, **overrides) -> PlannerBase:
    """Build a planner: `build_planner("paper")`, `build_planner(cfg, kind="ar")`.

    `backbone`: an optional frozen image backbone, (N, 3, H, W) uint8 -> (N, P, F);
    the default is the seeded conv patch encoder (backbone.py). `overrides` replace
    config fields, e.g. `build_planner("small", use_map=True)`.
    """
    if kind not in KINDS:
        raise KeyError(f"unknown planner kind {kind!r}; known kinds: {sorted(KINDS)}")
    return KINDS[kind](resolve_config(preset_or_config, **overrides), backbone=backbone)
