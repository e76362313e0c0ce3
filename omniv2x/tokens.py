"""Per-modality tokenisers (paper Sec. III-A): each maps one input to (B, n, D) tokens.

- VisualTokenizer: frozen backbone -> patch features -> one trainable linear layer to D;
  the T frames are concatenated along the sequence.
- NavTokenizer: a learned embedding of {0 left, 1 straight, 2 right}, one token.
- EgoStatusTokenizer: the ego's [speed, acceleration] through a small MLP, one token
  (only with `ego_status=True`; not in the paper).
- InfraEncoder: V2X object tokens (13-dim) and, optionally, MAP lanes, embedded
  separately and encoded together by a lightweight masked transformer (the paper encodes
  "objects and maps" with one lightweight transformer).
- LaneDecoder: the auxiliary head that reconstructs lane polylines from the map tokens;
  used only by the training loss, never at inference.

Departure (visual): the paper names no positional signal for the visual tokens
(DINOv3 features carry their own). Cross-attention is permutation-invariant over the
context, so without one the planner could not tell where a patch is or which frame it
came from; we add a learnable per-patch and a per-frame embedding after the projection.
"""

from __future__ import annotations

import torch
from torch import nn

from .backbone import ConvPatchEncoder
from .config import EGO_STATUS_DIM, NUM_NAV_COMMANDS, V2X_TOKEN_DIM, PlannerConfig
from .layers import EncoderLayer, FourierFeatures, Linear, key_padding_to_attn_mask


class VisualTokenizer(nn.Module):
    """camera (B, T, 3, H, W) uint8, or camera_features (B, T, P, F) -> (B, T*P, D)."""

    def __init__(self, cfg: PlannerConfig, backbone: nn.Module | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        if backbone is None:
            backbone = ConvPatchEncoder(cfg.backbone_channels, cfg.feature_dim, cfg.patch_size,
                                        cfg.backbone_seed)
        self.backbone = backbone.requires_grad_(False).eval()  # frozen, always
        self.proj = Linear(cfg.feature_dim, cfg.d_model)  # the only trainable visual layer
        self.patch_embed = nn.Parameter(torch.randn(cfg.patches_per_frame, cfg.d_model) * 0.02)
        self.frame_embed = nn.Parameter(torch.randn(cfg.num_frames, cfg.d_model) * 0.02)

    def train(self, mode: bool = True) -> "VisualTokenizer":
        super().train(mode)
        self.backbone.eval()  # e.g. batch norm or dropout in a user's backbone stay in eval
        return self

    @torch.no_grad()
    def features(self, camera: torch.Tensor) -> torch.Tensor:
        """(B, T, 3, H, W) uint8 -> (B, T, P, F) frozen backbone features."""
        B, T = camera.shape[:2]
        patches = self.backbone(camera.flatten(0, 1))  # (B*T, P, F)
        if patches.ndim != 3:
            raise ValueError(f"backbone must return (N, P, F) patches, got {tuple(patches.shape)}")
        return patches.reshape(B, T, *patches.shape[1:]).detach()  # (B, T, P, F)

    def forward(self, camera: torch.Tensor | None = None,
                features: torch.Tensor | None = None) -> torch.Tensor:
        cfg = self.cfg
        if features is None:
            features = self.features(camera)  # (B, T, P, F)
        B, T, P, F = features.shape
        if (T, P, F) != (cfg.num_frames, cfg.patches_per_frame, cfg.feature_dim):
            raise ValueError(
                f"visual features have (T, P, F) = {(T, P, F)}, config expects "
                f"{(cfg.num_frames, cfg.patches_per_frame, cfg.feature_dim)} "
                f"(num_frames, patches_per_frame, feature_dim)")
        tokens = self.proj(features.float())  # (B, T, P, D)
        tokens = tokens + self.patch_embed[None, None] + self.frame_embed[None, :, None]
        return tokens.reshape(B, T * P, cfg.d_model)  # (B, T*P, D)


class NavTokenizer(nn.Module):
    """nav (B,) int64 in {0 left, 1 straight, 2 right} -> (B, 1, D)."""

    def __init__(self, cfg: PlannerConfig) -> None:
        super().__init__()
        self.embed = nn.Embedding(NUM_NAV_COMMANDS, cfg.d_model)

    def forward(self, nav: torch.Tensor) -> torch.Tensor:
        return self.embed(nav)[:, None, :]  # (B, 1, D)


def _mlp(d_in: int, d_model: int) -> nn.Sequential:
    return nn.Sequential(Linear(d_in, d_model), nn.SiLU(),
                         Linear(d_model, d_model))


class EgoStatusTokenizer(nn.Module):
    """ego_status (B, 2) float [speed m/s, longitudinal acceleration m/s^2] -> (B, 1, D).

    The speed is divided by vel_scale_mps and the acceleration by accel_scale_mps2, so
    both enter the MLP at order one.
    """

    def __init__(self, cfg: PlannerConfig) -> None:
        super().__init__()
        scale = [1.0 / cfg.vel_scale_mps, 1.0 / cfg.accel_scale_mps2]
        self.register_buffer("scale", torch.tensor(scale), persistent=False)  # (2,)
        self.mlp = _mlp(EGO_STATUS_DIM, cfg.d_model)

    def forward(self, ego_status: torch.Tensor) -> torch.Tensor:
        return self.mlp(ego_status.float() * self.scale)[:, None, :]  # (B, 1, D)


class InfraEncoder(nn.Module):
    """V2X objects (B, M, 13) and lanes (B, Nl, Np, 2) -> object (B, M, D), lane (B, Nl, D).

    Input features: positions and sizes (m) / pos_scale_m, velocities (m/s) / vel_scale_mps,
    sin, cos and the class one-hot as they are, plus Fourier features of the x, y
    positions (wavelengths min_wavelength_m * 2^j, j < pos_freqs) so that lane-scale
    boundaries are easy to learn. Padded entries are replaced by zeros before encoding
    (NaN junk cannot leak) and their outputs are zeroed after it.
    """

    def __init__(self, cfg: PlannerConfig) -> None:
        super().__init__()
        self.cfg = cfg
        p, v = 1.0 / cfg.pos_scale_m, 1.0 / cfg.vel_scale_mps
        scale = [p, p, p, p, p, p, 1.0, 1.0, v, v, 1.0, 1.0, 1.0]
        self.register_buffer("object_scale", torch.tensor(scale), persistent=False)  # (13,)
        self.fourier = FourierFeatures(cfg.pos_freqs, cfg.min_wavelength_m)
        n_fourier = 2 * 2 * cfg.pos_freqs  # per (x, y) point
        self.object_embed = _mlp(V2X_TOKEN_DIM + n_fourier, cfg.d_model)
        self.lane_embed = (_mlp(cfg.lane_points * (2 + n_fourier), cfg.d_model)
                           if cfg.use_map else None)
        self.type_embed = nn.Parameter(torch.randn(2, cfg.d_model) * 0.02)  # object, lane
        self.layers = nn.ModuleList(
            EncoderLayer(cfg.d_model, cfg.infra_heads, cfg.mlp_ratio, cfg.dropout)
            for _ in range(cfg.infra_layers))
        self.norm = nn.LayerNorm(cfg.d_model)

    def forward(self, v2x: torch.Tensor | None, v2x_mask: torch.Tensor | None,
                lanes: torch.Tensor | None, lane_mask: torch.Tensor | None,
                ) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        tokens, masks = [], []
        if v2x is not None:
            v2x = torch.where(v2x_mask[..., None], v2x, 0.0)  # (B, M, 13)
            feats = torch.cat([v2x * self.object_scale, self.fourier(v2x[..., :2])], dim=-1)
            tokens.append(self.object_embed(feats) + self.type_embed[0])  # (B, M, D)
            masks.append(v2x_mask)
        if lanes is not None:
            lanes = torch.where(lane_mask[..., None, None], lanes, 0.0)  # (B, Nl, Np, 2)
            feats = torch.cat([lanes / self.cfg.pos_scale_m, self.fourier(lanes)], dim=-1)
            tokens.append(self.lane_embed(feats.flatten(2)) + self.type_embed[1])  # (B, Nl, D)
            masks.append(lane_mask)
        if not tokens:
            return None, None
        x = torch.cat(tokens, dim=1)  # (B, N, D)
        mask = torch.cat(masks, dim=1)  # (B, N)
        attn_mask = key_padding_to_attn_mask(mask)  # (B, 1, 1, N)
        for layer in self.layers:
            x = layer(x, attn_mask)  # (B, N, D)
        x = self.norm(x) * mask[..., None]  # (B, N, D), padded tokens zeroed
        M = v2x.shape[1] if v2x is not None else 0
        objects = x[:, :M] if v2x is not None else None  # (B, M, D)
        lane_tokens = x[:, M:] if lanes is not None else None  # (B, Nl, D)
        return objects, lane_tokens


class LaneDecoder(nn.Module):
    """Auxiliary map reconstruction: lane tokens (B, Nl, D) -> polylines (B, Nl, Np, 2) in m.

    Training only: it forces the lane encoder to keep the lanes' geometry (paper Sec.
    III-C) and is never evaluated by `sample`, so it costs nothing at inference.
    """

    def __init__(self, cfg: PlannerConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.mlp = nn.Sequential(Linear(cfg.d_model, cfg.d_model), nn.SiLU(),
                                 Linear(cfg.d_model, 2 * cfg.lane_points))

    def forward(self, lane_tokens: torch.Tensor) -> torch.Tensor:
        B, Nl, _ = lane_tokens.shape
        scaled = self.mlp(lane_tokens).view(B, Nl, self.cfg.lane_points, 2)  # (B, Nl, Np, 2)
        return scaled * self.cfg.pos_scale_m  # (B, Nl, Np, 2) m

    def loss(self, lane_tokens: torch.Tensor, lanes: torch.Tensor,
             lane_mask: torch.Tensor) -> torch.Tensor:
        """MSE in pos_scale_m units over real lanes only (0 when no lane is real)."""
        pred = self.mlp(lane_tokens)  # (B, Nl, 2*Np)
        target = torch.where(lane_mask[..., None, None], lanes, 0.0).flatten(2)
        target = target / self.cfg.pos_scale_m  # (B, Nl, 2*Np)
        err = ((pred - target) ** 2).mean(dim=-1)  # (B, Nl)
        weight = lane_mask.float()  # (B, Nl)
        return (err * weight).sum() / weight.sum().clamp_min(1.0)
