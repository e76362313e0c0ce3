"""The autoregressive baseline (the paper's AR ablation, Sec. IV): prefix conditioning.

The same tokenisers build the context C (context.py); a transformer then runs over the
joint sequence [C ; w_1 .. w_H] with a prefix-LM mask (context tokens attend to the real
context bidirectionally, waypoint token i attends to the real context and waypoint tokens
<= i) and regresses displacement i from token i. Token 1 is a learned BOS, token i > 1
embeds the previous displacement d_{i-1}. Attention over the joint sequence costs
O((L + H)^2), against O(L H + H^2) for the flow planner's cross-attention injection.

Training: teacher forcing, MSE on normalised displacements (+ the map auxiliary loss).
Sampling: prefill C once, then H incremental steps with a key/value cache, so the
baseline is as fast as prefix conditioning can be. It is a deterministic regressor:
`steps` and `generator` of `sample` are accepted for the shared interface and unused.
Choice: waypoint slots carry learned position embeddings (the causal mask orders them).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .config import PlannerConfig
from .layers import EncoderLayer, Linear, key_padding_to_attn_mask
from .planner import PlannerBase, register_kind


def prefix_lm_mask(ctx_mask: torch.Tensor, n: int) -> torch.Tensor:
    """(B, L) context key mask, n waypoint tokens -> (B, 1, L+n, L+n) attention mask."""
    B, L = ctx_mask.shape
    allowed = torch.ones(L + n, L + n, dtype=torch.bool, device=ctx_mask.device).tril()
    allowed[:, :L] = True  # every row sees the whole context; context rows see no waypoints
    keys = torch.cat([ctx_mask, ctx_mask.new_ones(B, n)], dim=1)  # (B, L+n)
    return allowed[None, None] & keys[:, None, None, :]  # (B, 1, L+n, L+n)


@register_kind("ar")
class ARPlanner(PlannerBase):
    def __init__(self, cfg: PlannerConfig, backbone: nn.Module | None = None) -> None:
        super().__init__(cfg, backbone)
        D = cfg.d_model
        self.in_proj = Linear(2, D)  # previous displacement -> token
        self.bos = nn.Parameter(torch.randn(D) * 0.02)
        self.pos_embed = nn.Parameter(torch.randn(cfg.horizon, D) * 0.02)
        self.blocks = nn.ModuleList(EncoderLayer(D, cfg.n_heads, cfg.mlp_ratio, cfg.dropout)
                                    for _ in range(cfg.n_blocks))
        self.norm = nn.LayerNorm(D)
        self.head = Linear(D, 2)

    def waypoint_tokens(self, x: torch.Tensor) -> torch.Tensor:
        """Teacher-forcing inputs from normalised displacements x (B, H, 2) -> (B, H, D)."""
        B = x.shape[0]
        bos = self.bos.expand(B, 1, -1)  # (B, 1, D)
        return torch.cat([bos, self.in_proj(x[:, :-1])], dim=1) + self.pos_embed  # (B, H, D)

    def predict(self, tokens: torch.Tensor, ctx_mask: torch.Tensor,
                x: torch.Tensor) -> torch.Tensor:
        """Joint forward over [C ; waypoint tokens]: C (B, L, D), x (B, H, 2) -> (B, H, 2)."""
        L = tokens.shape[1]
        seq = torch.cat([tokens, self.waypoint_tokens(x)], dim=1)  # (B, L+H, D)
        allowed = prefix_lm_mask(ctx_mask, x.shape[1])  # (B, 1, L+H, L+H) bool
        mask = torch.zeros(allowed.shape, dtype=seq.dtype, device=seq.device).masked_fill(
            ~allowed, float("-inf"))  # additive, built once for all blocks
        for blk in self.blocks:
            seq = blk(seq, mask)  # (B, L+H, D)
        return self.head(self.norm(seq[:, L:]))  # (B, H, 2)

    def loss(self, batch: dict, generator: torch.Generator | None = None) -> dict:
        """{"loss", "regression", ["map_recon"]}: teacher-forced MSE in normalised units."""
        ctx = self.encode(batch)  # validates the batch
        x1 = self.target(batch)  # (B, H, 2)
        pred = self.predict(ctx.tokens, ctx.mask, x1)  # (B, H, 2)
        losses = {"regression": F.mse_loss(pred, x1), **self.aux_losses(ctx, batch)}
        losses["loss"] = sum(losses.values())
        return losses

    @torch.no_grad()
    def sample(self, batch: dict, steps: int | None = None,
               generator: torch.Generator | None = None) -> torch.Tensor:
        """Prefill the context, then H cached steps -> (B, H, 2) displacements, m."""
        ctx = self.encode(batch)
        B, L, D = ctx.tokens.shape
        h = ctx.tokens  # (B, L, D)
        prefill_mask = key_padding_to_attn_mask(ctx.mask)  # (B, 1, 1, L)
        cache = []
        for blk in self.blocks:
            h, kv = blk.forward_cached(h, prefill_mask)  # (B, L, D)
            cache.append(kv)
        token = (self.bos + self.pos_embed[0]).expand(B, 1, D)  # (B, 1, D)
        preds = []
        for i in range(self.cfg.horizon):
            keys = torch.cat([ctx.mask, ctx.mask.new_ones(B, i + 1)], dim=1)  # (B, L+i+1)
            h = token
            for j, blk in enumerate(self.blocks):
                h, cache[j] = blk.forward_cached(h, keys[:, None, None, :], cache[j])  # (B, 1, D)
            pred = self.head(self.norm(h))  # (B, 1, 2)
            preds.append(pred)
            if i + 1 < self.cfg.horizon:
                token = self.in_proj(pred) + self.pos_embed[i + 1]  # (B, 1, D)
        return self.normalizer.denormalize(torch.cat(preds, dim=1))  # (B, H, 2)
