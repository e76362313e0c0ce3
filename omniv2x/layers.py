"""Building blocks shared by the tokenisers and both planners.

Attention masks follow torch's `scaled_dot_product_attention`: a bool mask where True
means "may attend", or an additive float mask (0 or -inf) built once and reused. Key
padding masks are (B, L) bools, True = real token.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


class Linear(nn.Module):
    """y = x W + b with W stored (in, out); initialised like nn.Linear.

    Why not nn.Linear: on the planner's batch-1 shapes MKL's GEMM is much faster with the
    weight in this layout (measured (6, 128) x (128, 384): about 7 us against 12 us on one
    core), and a 20-step plan runs hundreds of such products. 2-D inputs (token rows) go
    straight to one addmm.
    """

    def __init__(self, d_in: int, d_out: int, bias: bool = True) -> None:
        super().__init__()
        bound = 1.0 / math.sqrt(d_in)
        self.weight = nn.Parameter(torch.empty(d_in, d_out).uniform_(-bound, bound))  # (in, out)
        self.bias = nn.Parameter(torch.empty(d_out).uniform_(-bound, bound)) if bias else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim == 2:  # rows: one matrix product, the hot path of the flow blocks
            return x @ self.weight if self.bias is None else torch.addmm(self.bias, x, self.weight)
        return self(x.reshape(-1, x.shape[-1])).view(*x.shape[:-1], self.weight.shape[1])


def split_heads(x: torch.Tensor, n_heads: int) -> torch.Tensor:
    B, N, D = x.shape
    return x.view(B, N, n_heads, D // n_heads).transpose(1, 2)  # (B, h, N, hd)


def merge_heads(x: torch.Tensor) -> torch.Tensor:
    B, h, N, hd = x.shape
    return x.transpose(1, 2).reshape(B, N, h * hd)  # (B, N, D)


def key_padding_to_attn_mask(key_mask: torch.Tensor) -> torch.Tensor:
    """(B, L) bool, True = real -> (B, 1, 1, L) attention mask.

    A row with no real key would make softmax undefined; such rows attend to every key
    instead. Their outputs are junk by construction and every caller masks them out.
    """
    empty = ~key_mask.any(dim=-1, keepdim=True)  # (B, 1)
    return (key_mask | empty)[:, None, None, :]  # (B, 1, 1, L)


def additive_attn_mask(key_mask: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """(B, L) bool, True = real -> (B, 1, 1, L) float mask, 0 or -inf (built once, reused)."""
    allowed = key_padding_to_attn_mask(key_mask)  # (B, 1, 1, L) bool
    return torch.zeros(allowed.shape, dtype=dtype, device=key_mask.device).masked_fill(
        ~allowed, float("-inf"))


class RotaryEmbedding(nn.Module):
    """Rotary position embedding (RoFormer) over the token axis of (B, N, k * head_dim).

    Every head_dim-wide group of channels (a head of q, of k, or of both side by side) is
    rotated in interleaved pairs (2i, 2i+1) by the angle n * base^(-2i / head_dim) for the
    token at position n, as one complex product.
    """

    def __init__(self, head_dim: int, n_positions: int, base: float = 10000.0) -> None:
        super().__init__()
        self.head_dim = head_dim
        inv_freq = 1.0 / base ** (torch.arange(0, head_dim, 2).float() / head_dim)  # (hd/2,)
        angles = torch.arange(n_positions).float()[:, None] * inv_freq[None, :]  # (N, hd/2)
        # A deterministic function of the config: not saved in checkpoints.
        self.register_buffer("rotation", torch.polar(torch.ones_like(angles), angles)[:, None],
                             persistent=False)  # (N, 1, hd/2) complex64

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, N, D = x.shape
        pairs = torch.view_as_complex(x.reshape(B, N, D // self.head_dim, self.head_dim // 2, 2))
        return torch.view_as_real(pairs * self.rotation[:N]).reshape(B, N, D)  # (B, N, D)


class SelfAttention(nn.Module):
    def __init__(self, d_model: int, n_heads: int, dropout: float) -> None:
        super().__init__()
        self.n_heads = n_heads
        self.dropout = dropout
        self.qkv = Linear(d_model, 3 * d_model)
        self.proj = Linear(d_model, d_model)

    def forward(self, x: torch.Tensor, attn_mask: torch.Tensor | None = None) -> torch.Tensor:
        q, k, v = self.qkv(x).chunk(3, dim=-1)  # (B, N, D) each
        q, k, v = (split_heads(t, self.n_heads) for t in (q, k, v))  # (B, h, N, hd)
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=attn_mask,
                                           dropout_p=self.dropout if self.training else 0.0)
        return self.proj(merge_heads(y))  # (B, N, D)

    def forward_cached(self, x: torch.Tensor, attn_mask: torch.Tensor | None,
                       past_kv: tuple[torch.Tensor, torch.Tensor] | None = None,
                       ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """Incremental decoding: the new tokens x (B, n, D) attend to past keys/values and
        to themselves; returns the output and the grown (B, h, N_past + n, hd) keys/values."""
        q, k, v = self.qkv(x).chunk(3, dim=-1)  # (B, n, D) each
        q, k, v = (split_heads(t, self.n_heads) for t in (q, k, v))  # (B, h, n, hd)
        if past_kv is not None:
            k = torch.cat([past_kv[0], k], dim=2)  # (B, h, N, hd)
            v = torch.cat([past_kv[1], v], dim=2)  # (B, h, N, hd)
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=attn_mask)
        return self.proj(merge_heads(y)), (k, v)  # (B, n, D)


class MLP(nn.Module):
    def __init__(self, d_model: int, ratio: float, dropout: float) -> None:
        super().__init__()
        hidden = int(round(d_model * ratio))
        self.fc = Linear(d_model, hidden)
        self.out = Linear(hidden, d_model)
        self.dropout = dropout

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.out(F.silu(self.fc(x)))  # (B, N, D)
        if self.training and self.dropout > 0:
            y = F.dropout(y, self.dropout)
        return y


class EncoderLayer(nn.Module):
    """Pre-LN transformer layer: masked self-attention then MLP."""

    def __init__(self, d_model: int, n_heads: int, mlp_ratio: float, dropout: float) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(d_model)
        self.attn = SelfAttention(d_model, n_heads, dropout)
        self.norm2 = nn.LayerNorm(d_model)
        self.mlp = MLP(d_model, mlp_ratio, dropout)

    def forward(self, x: torch.Tensor, attn_mask: torch.Tensor | None) -> torch.Tensor:
        x = x + self.attn(self.norm1(x), attn_mask)  # (B, N, D)
        return x + self.mlp(self.norm2(x))  # (B, N, D)

    def forward_cached(self, x: torch.Tensor, attn_mask: torch.Tensor | None,
                       past_kv: tuple[torch.Tensor, torch.Tensor] | None = None,
                       ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        y, kv = self.attn.forward_cached(self.norm1(x), attn_mask, past_kv)  # (B, n, D)
        x = x + y
        return x + self.mlp(self.norm2(x)), kv  # (B, n, D)


class FourierFeatures(nn.Module):
    """Coordinates (..., C) in metres -> (..., 2 * C * n) sin/cos features at wavelengths
    min_wavelength * 2^j, j = 0..n-1 (Fourier features, Tancik et al. 2020): they let a
    small MLP draw sharp spatial boundaries such as "inside the ego lane"."""

    def __init__(self, n_freqs: int, min_wavelength: float) -> None:
        super().__init__()
        wavelengths = min_wavelength * 2.0 ** torch.arange(n_freqs).float()  # (n,) m
        self.register_buffer("freqs", 2 * math.pi / wavelengths, persistent=False)  # (n,) rad/m

    def forward(self, coords: torch.Tensor) -> torch.Tensor:
        angles = (coords[..., None] * self.freqs).flatten(-2)  # (..., C*n)
        return torch.cat([angles.sin(), angles.cos()], dim=-1)  # (..., 2*C*n)


class TimestepEmbedding(nn.Module):
    """Flow time t in [0, 1] -> (B, D): sinusoidal features of 1000 t, then an MLP."""

    def __init__(self, d_model: int, n_freqs: int = 128) -> None:
        super().__init__()
        freqs = torch.exp(-math.log(10000.0) * torch.arange(n_freqs).float() / n_freqs)
        self.register_buffer("freqs", freqs, persistent=False)  # (F,)
        self.mlp = nn.Sequential(Linear(2 * n_freqs, d_model), nn.SiLU(),
                                 Linear(d_model, d_model))

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        args = 1000.0 * t[:, None] * self.freqs[None, :]  # (B, F)
        return self.mlp(torch.cat([args.cos(), args.sin()], dim=-1))  # (B, D)
