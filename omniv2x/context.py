"""The context sequence C: every modality tokenised, normalised, tagged and concatenated.

This is where the planner consumes its batch. Batch dict (batch first, torch tensors):

    camera           (B, T=2, 3, H=64, W=192) uint8   front camera frames (t - 0.5 s, t)
    camera_features  (B, T, P, F) float               frozen-backbone features instead of
                                                      `camera` (give one of the two, or none)
    nav              (B,) int64                       0 left, 1 straight, 2 right (required)
    ego_status       (B, 2) float32                   [speed m/s, longitudinal acceleration
                                                      m/s^2], acceleration = (v_t - v_{t-0.5 s})
                                                      / 0.5 s, 0 at an episode's first step;
                                                      required with ego_status=True, ignored
                                                      without
    v2x              (B, M, 13) float32               SDSM objects in the ego frame:
                                                      [x, y, z, l, w, h, sin, cos, vx, vy,
                                                       c_veh, c_ped, c_cyc]; m, m/s
    v2x_mask         (B, M) bool                      True = real object; required with v2x
    map              (B, Nl, Np, 2) float32           MAP lane polylines in the ego frame, m
    map_mask         (B, Nl) bool                     True = real lane; required with map
    disp             (B, 6, 2) float32                target step-wise displacements, m
                                                      (ego frame, x forward, y left); loss only

M and Nl may be any length (padding is free); the real tokens per sample must fit the
budgets `max_objects` (16) and `max_lanes` (32). A batch without `v2x` / `map` is
ego-only: those tokens are simply absent and the same weights run (this is what lets
ego-only pretraining transfer to V2X fine-tuning, paper Sec. III-C).

C = [LN(C_fv) + S_fv ; LN(C_nav) + S_nav ; LN(C_ego) + S_ego ; LN(C_v2x) + S_v2x ;
     LN(C_map) + S_map]
with a joint (B, L) padding mask (paper Eq. 2; the map segment is the paper's optional
one, the ego-status segment is ours and present only with `ego_status=True`).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import nn

from .config import EGO_STATUS_DIM, NUM_NAV_COMMANDS, V2X_TOKEN_DIM, PlannerConfig
from .tokens import (
    EgoStatusTokenizer,
    InfraEncoder,
    LaneDecoder,
    NavTokenizer,
    VisualTokenizer,
)

SEGMENTS = ("camera", "nav", "v2x", "map")  # the paper's segments, rows of `segment`
KNOWN_KEYS = {"camera", "camera_features", "nav", "ego_status", "v2x", "v2x_mask", "map", "map_mask",
              "disp"}


class Context(NamedTuple):
    tokens: torch.Tensor  # (B, L, D)
    mask: torch.Tensor  # (B, L) bool, True = real token
    lane_tokens: torch.Tensor | None  # (B, Nl, D) encoder output, for the reconstruction loss


def pool_tokens(tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(B, D) the mean of the real context tokens (B, L, D) under ``mask`` (B, L): one
    summary of the context (what an RL head reads)."""
    w = mask.to(tokens.dtype).unsqueeze(-1)  # (B, L, 1)
    return (tokens * w).sum(dim=1) / w.sum(dim=1).clamp(min=1.0)


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(f"planner batch: {message}")


def validate_batch(batch: dict, cfg: PlannerConfig) -> int:
    """Check keys, shapes and dtypes against the contract above; returns B."""
    unknown = sorted(set(batch) - KNOWN_KEYS)
    _require(not unknown, f"unknown keys {unknown}; known keys are {sorted(KNOWN_KEYS)}")
    _require("nav" in batch, "'nav' (B,) int64 is required")
    nav = batch["nav"]
    _require(nav.ndim == 1 and nav.dtype == torch.int64,
             f"'nav' must be (B,) int64, got {tuple(nav.shape)} {nav.dtype}")
    B = nav.shape[0]
    if not bool(((nav >= 0) & (nav < NUM_NAV_COMMANDS)).all()):
        raise ValueError(f"planner batch: 'nav' values must be in {{0, 1, 2}}, "
                         f"got {sorted(set(nav.tolist()))}")
    _require(not ("camera" in batch and "camera_features" in batch),
             "give 'camera' or 'camera_features', not both")
    if "camera" in batch:
        cam = batch["camera"]
        expected = (B, cfg.num_frames, 3, cfg.image_height, cfg.image_width)
        _require(tuple(cam.shape) == expected and cam.dtype == torch.uint8,
                 f"'camera' must be {expected} uint8, got {tuple(cam.shape)} {cam.dtype}")
    if "camera_features" in batch:
        feats = batch["camera_features"]
        _require(feats.ndim == 4 and feats.shape[0] == B and feats.is_floating_point(),
                 f"'camera_features' must be (B={B}, T, P, F) float, "
                 f"got {tuple(feats.shape)} {feats.dtype}")
    for key, mask_key, tail, budget in (("v2x", "v2x_mask", (V2X_TOKEN_DIM,), cfg.max_objects),
                                        ("map", "map_mask", (cfg.lane_points, 2), cfg.max_lanes)):
        if key not in batch:
            _require(mask_key not in batch, f"'{mask_key}' given without '{key}'")
            continue
        _require(mask_key in batch, f"'{key}' needs '{mask_key}' (B, N) bool")
        x, mask = batch[key], batch[mask_key]
        _require(x.ndim == 2 + len(tail) and x.shape[0] == B and tuple(x.shape[2:]) == tail
                 and x.is_floating_point(),
                 f"'{key}' must be (B={B}, N, {', '.join(map(str, tail))}) float, "
                 f"got {tuple(x.shape)} {x.dtype}")
        _require(mask.dtype == torch.bool and tuple(mask.shape) == tuple(x.shape[:2]),
                 f"'{mask_key}' must be {tuple(x.shape[:2])} bool, "
                 f"got {tuple(mask.shape)} {mask.dtype}")
        most = int(mask.sum(dim=1).max()) if mask.numel() else 0
        _require(most <= budget, f"{most} real '{key}' tokens in one sample exceed the "
                                 f"budget of {budget}")
    _require(not ("map" in batch and not cfg.use_map),
             "batch has 'map' but the config has use_map=False")
    if cfg.ego_status:
        if "ego_status" not in batch:
            raise KeyError(f"planner batch: 'ego_status' (B, {EGO_STATUS_DIM}) float32 [speed m/s, "
                           "acceleration m/s^2] is required: the config has ego_status=True")
        ego = batch["ego_status"]
        _require(tuple(ego.shape) == (B, EGO_STATUS_DIM) and ego.is_floating_point(),
                 f"'ego_status' must be (B={B}, {EGO_STATUS_DIM}) float, "
                 f"got {tuple(ego.shape)} {ego.dtype}")
    if "disp" in batch:
        disp = batch["disp"]
        _require(tuple(disp.shape) == (B, cfg.horizon, 2) and disp.is_floating_point(),
                 f"'disp' must be (B={B}, {cfg.horizon}, 2) float, got {tuple(disp.shape)}")
    return B


class ContextEncoder(nn.Module):
    def __init__(self, cfg: PlannerConfig, backbone: nn.Module | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        self.visual = VisualTokenizer(cfg, backbone)
        self.nav = NavTokenizer(cfg)
        self.infra = InfraEncoder(cfg)
        self.lane_decoder = LaneDecoder(cfg) if cfg.use_map else None
        self.norms = nn.ModuleDict({name: nn.LayerNorm(cfg.d_model) for name in SEGMENTS})
        self.segment = nn.Parameter(torch.randn(len(SEGMENTS), cfg.d_model) * 0.02)  # (4, D)
        # The ego-status segment has modules of its own, built only when enabled, so a
        # planner without it has exactly the weights (and checkpoints) it had before.
        self.ego_status = EgoStatusTokenizer(cfg) if cfg.ego_status else None
        if cfg.ego_status:
            self.ego_status_norm = nn.LayerNorm(cfg.d_model)
            self.ego_status_segment = nn.Parameter(torch.randn(cfg.d_model) * 0.02)  # (D,)

    def forward(self, batch: dict) -> Context:
        B = validate_batch(batch, self.cfg)
        nav = batch["nav"]
        segments: list[tuple[torch.Tensor, torch.Tensor]] = []  # (B, n, D) tagged, (B, n) mask

        def add(i: int, x: torch.Tensor, mask: torch.Tensor) -> None:
            segments.append((self.norms[SEGMENTS[i]](x) + self.segment[i], mask))

        if "camera" in batch or "camera_features" in batch:
            fv = self.visual(batch.get("camera"), batch.get("camera_features"))  # (B, T*P, D)
            add(0, fv, torch.ones(fv.shape[:2], dtype=torch.bool, device=fv.device))
        add(1, self.nav(nav), torch.ones(B, 1, dtype=torch.bool, device=nav.device))
        if self.ego_status is not None:
            ego = self.ego_status(batch["ego_status"])  # (B, 1, D)
            segments.append((self.ego_status_norm(ego) + self.ego_status_segment,
                             torch.ones(B, 1, dtype=torch.bool, device=ego.device)))
        objects, lanes = self.infra(batch.get("v2x"), batch.get("v2x_mask"),
                                    batch.get("map"), batch.get("map_mask"))
        if objects is not None:
            add(2, objects, batch["v2x_mask"])  # (B, M, D)
        if lanes is not None:
            add(3, lanes, batch["map_mask"])  # (B, Nl, D)
        tokens, masks = zip(*segments)
        return Context(torch.cat(tokens, dim=1), torch.cat(masks, dim=1), lanes)  # (B, L, D)

    def map_loss(self, context: Context, batch: dict) -> torch.Tensor | None:
        """Auxiliary lane reconstruction loss, or None when the batch has no map."""
        if self.lane_decoder is None or context.lane_tokens is None:
            return None
        return self.lane_decoder.loss(context.lane_tokens, batch["map"], batch["map_mask"])
