"""The OmniV2X generative planner: a rectified-flow transformer (paper Sec. III-B).

The planner generates H = 6 step-wise displacements (never absolute waypoints, see
targets.py) by integrating a learned velocity field from noise (t = 0) to data (t = 1):
x_t = t x_1 + (1 - t) x_0, target velocity x_1 - x_0, MSE loss (sampling.py states the
convention once for the codebase).

Each block, for the H waypoint tokens only:
    self-attention among the H tokens, with rotary position embedding (RoPE)  O(H^2)
    cross-attention from the H tokens to the context C                        O(L H)
    MLP
There is no self-attention over the context, so a block costs O(L H + H^2), and the
context's keys and values (one projection per block) depend only on C: a plan projects
them once and reuses them at every ODE step (`PlanContext.kv`).

Choices where the paper is silent (nothing in this file departs from it):
- Timestep conditioning: adaLN with a *shared* modulation MLP plus a learnable per-block
  offset table (PixArt-alpha's "adaLN-single"); gates start at zero (adaLN-Zero), so every
  block starts as the identity. Per-block adaLN layers (DiT) would put the `paper` preset
  at 63.7 M trainable parameters, far over the paper's 44 M; the shared one lands at 43.8 M.
  The scale entries multiply directly (table initialised to 1), i.e. x * scale + shift.
- Training time: t is drawn uniformly from the 100-point grid {0, 0.01, .., 0.99}
  (`train_time_steps`), the grid the paper "trains the ODE integration" on; a 20-step
  plan evaluates t = 0, 0.05, .., 0.95, a subset of it. `train_time_steps=0` draws
  t ~ U[0, 1) instead.
- RoPE is applied in the waypoint self-attention only; context tokens carry no time index.
- MLPs use SiLU (torch's tanh-GELU was several times slower on CPU at batch 64).
- Batches of S states per context (`velocity` takes (B, S, H, 2)) fold into the cross-
  attention's query length, so S chain states are scored against one K/V copy.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from .config import PlannerConfig
from .context import Context
from .layers import Linear, RotaryEmbedding, TimestepEmbedding, additive_attn_mask
from .planner import PlannerBase, register_kind
from .sampling import (
    StochasticPlan,
    chain_log_prob,
    check_steps,
    euler,
    interpolate,
    stochastic_euler,
    time_grid,
)

N_MOD = 9  # shift, scale, gate for each of self-attention, cross-attention and MLP
EPS = 1e-6


class PlanContext(NamedTuple):
    tokens: torch.Tensor  # (B, L, D) context C
    attn_mask: torch.Tensor  # (B, 1, 1, L) float, 0 = may attend, -inf = padding
    kv: list[tuple[torch.Tensor, torch.Tensor]] | None  # per block (B, h, L, hd) x 2, or None


class TimeCondition(NamedTuple):
    """adaLN modulation vectors: (N, 1, D) for one flow time per row of H tokens
    (training, re-scoring), or (D,) for one time shared by the whole batch (sampling)."""
    blocks: list[tuple[torch.Tensor, ...]]  # per block: shift, scale, gate x (self, cross, mlp)
    final: tuple[torch.Tensor, torch.Tensor]  # output layer's shift, scale


def modulated_norm(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """LayerNorm(x) * scale + shift for token rows x (N*H, D)."""
    D = x.shape[-1]
    if shift.ndim == 1:  # one time for all rows: fused into the norm
        return F.layer_norm(x, (D,), scale, shift, EPS)  # (N*H, D)
    x = F.layer_norm(x, (D,), eps=EPS).view(shift.shape[0], -1, D)  # (N, H, D)
    return torch.addcmul(shift, x, scale).view(-1, D)  # (N*H, D)


def gated_add(x: torch.Tensor, gate: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """x + gate * y for token rows x, y (N*H, D)."""
    if gate.ndim == 1:
        return torch.addcmul(x, gate, y)  # (N*H, D)
    N, D = gate.shape[0], x.shape[-1]
    return torch.addcmul(x.view(N, -1, D), gate, y.view(N, -1, D)).view(-1, D)  # (N*H, D)


class FlowBlock(nn.Module):
    """Self-attention among each row's H tokens (RoPE), cross-attention to the context,
    MLP; each sub-layer adaLN-modulated and gated.

    Tokens travel as rows x (N*H, D), N = B*S rows of H waypoint tokens, so every linear
    layer is one matrix product (what keeps a batch-1 plan fast on a CPU core).
    """

    def __init__(self, cfg: PlannerConfig) -> None:
        super().__init__()
        D = cfg.d_model
        self.n_heads = cfg.n_heads
        self.dropout = cfg.dropout
        self.qkv = Linear(D, 3 * D)  # self-attention
        self.attn_out = Linear(D, D)
        self.cross_q = Linear(D, D)  # cross-attention; keys/values from the context
        self.cross_kv = Linear(D, 2 * D)
        self.cross_out = Linear(D, D)
        self.fc = Linear(D, int(round(D * cfg.mlp_ratio)))  # MLP
        self.fc_out = Linear(self.fc.weight.shape[1], D)
        table = torch.zeros(N_MOD, D)  # rows: shift, scale, gate x (self, cross, mlp)
        table[1::3] = 1.0  # scales start at 1, shifts and gates at 0
        self.modulation = nn.Parameter(table)  # per-block adaLN-single offsets

    def project_kv(self, context: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Context (B, L, D) -> keys, values (B, h, L, hd); depends on the context only."""
        B, L, D = context.shape
        kv = self.cross_kv(context).view(B, L, 2, self.n_heads, D // self.n_heads)
        return kv[:, :, 0].transpose(1, 2), kv[:, :, 1].transpose(1, 2)  # (B, h, L, hd) each

    def _drop(self, y: torch.Tensor) -> torch.Tensor:
        return F.dropout(y, self.dropout) if self.training and self.dropout > 0 else y

    def forward(self, x: torch.Tensor, H: int, mods: tuple[torch.Tensor, ...],
                kv: tuple[torch.Tensor, torch.Tensor], attn_mask: torch.Tensor,
                rope: RotaryEmbedding) -> torch.Tensor:
        shift1, scale1, gate1, shift2, scale2, gate2, shift3, scale3, gate3 = mods
        NH, D = x.shape
        N, B, h = NH // H, kv[0].shape[0], self.n_heads
        # self-attention among the H tokens of each row, RoPE on queries and keys
        qkv = self.qkv(modulated_norm(x, shift1, scale1)).view(N, H, 3 * D)  # (N, H, 3D)
        qk = rope(qkv[..., :2 * D]).view(N, H, 2, h, D // h)  # (N, H, 2, h, hd)
        q, k = qk[:, :, 0].transpose(1, 2), qk[:, :, 1].transpose(1, 2)  # (N, h, H, hd)
        v = qkv[..., 2 * D:].view(N, H, h, D // h).transpose(1, 2)  # (N, h, H, hd)
        y = F.scaled_dot_product_attention(q, k, v)  # (N, h, H, hd)
        y = self.attn_out(y.transpose(1, 2).reshape(NH, D))  # (N*H, D)
        x = gated_add(x, gate1, self._drop(y))
        # cross-attention: the S*H queries of a context against its L keys/values
        q = self.cross_q(modulated_norm(x, shift2, scale2))  # (N*H, D)
        q = q.view(B, NH // B, h, D // h).transpose(1, 2)  # (B, h, S*H, hd)
        y = F.scaled_dot_product_attention(q, kv[0], kv[1], attn_mask=attn_mask)  # (B, h, S*H, hd)
        y = self.cross_out(y.transpose(1, 2).reshape(NH, D))  # (N*H, D)
        x = gated_add(x, gate2, self._drop(y))
        # MLP
        y = self.fc_out(F.silu(self.fc(modulated_norm(x, shift3, scale3))))  # (N*H, D)
        return gated_add(x, gate3, self._drop(y))  # (N*H, D)


@register_kind("flow")
class FlowPlanner(PlannerBase):
    def __init__(self, cfg: PlannerConfig, backbone: nn.Module | None = None) -> None:
        super().__init__(cfg, backbone)
        D = cfg.d_model
        self.in_proj = Linear(2, D)
        self.time_embed = TimestepEmbedding(D)
        self.adaln = Linear(D, N_MOD * D)  # shared by all blocks (applied to SiLU(t_emb))
        self.blocks = nn.ModuleList(FlowBlock(cfg) for _ in range(cfg.n_blocks))
        self.rope = RotaryEmbedding(cfg.head_dim, cfg.horizon)
        self.final_adaln = Linear(D, 2 * D)
        self.out_proj = Linear(D, 2)
        for zero in (self.adaln, self.final_adaln, self.out_proj):  # adaLN-Zero start
            nn.init.zeros_(zero.weight)
            nn.init.zeros_(zero.bias)
        with torch.no_grad():
            self.final_adaln.bias[D:] = 1.0  # output scale starts at 1

    # --- the velocity field v(x_t, t | C) ---

    def plan_context(self, batch: dict, reuse_kv: bool = True, context: Context | None = None) -> PlanContext:
        """Encode the context once per plan (or take ``context``, ``encode(batch)`` already
        computed); with reuse_kv, project every block's K/V too."""
        ctx = self.encode(batch) if context is None else context
        return self.plan_from_context(ctx.tokens, ctx.mask, reuse_kv)

    def plan_from_context(self, tokens: torch.Tensor, mask: torch.Tensor, reuse_kv: bool = True) -> PlanContext:
        """The PlanContext of encoded context tokens (B, L, D) and their mask (B, L): what a
        caller that reads the context itself (an RL policy's noise head) plans from."""
        kv = [blk.project_kv(tokens) for blk in self.blocks] if reuse_kv else None
        return PlanContext(tokens, additive_attn_mask(mask, tokens.dtype), kv)

    def _modulation(self, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Flow times t (N,) -> block modulation (N, n_blocks, 9, D), final (N, 2, D)."""
        D = self.cfg.d_model
        temb = F.silu(self.time_embed(t))  # (N, D)
        shared = self.adaln(temb).view(-1, 1, N_MOD, D)  # (N, 1, 9, D)
        offsets = torch.stack([blk.modulation for blk in self.blocks])  # (n_blocks, 9, D)
        return shared + offsets, self.final_adaln(temb).view(-1, 2, D)

    def condition(self, t: torch.Tensor) -> TimeCondition:
        """One flow time per row of H tokens: t (N,) -> vectors (N, 1, D)."""
        blocks, final = self._modulation(t)  # (N, nb, 9, D), (N, 2, D)
        N, nb, _, D = blocks.shape
        vecs = blocks.permute(1, 2, 0, 3).reshape(nb * N_MOD, N, 1, D).unbind(0)
        fin = final.transpose(0, 1)[:, :, None].unbind(0)  # 2 x (N, 1, D)
        return TimeCondition([vecs[i * N_MOD:(i + 1) * N_MOD] for i in range(nb)], fin)

    def grid_conditions(self, steps: int, device: torch.device) -> list[TimeCondition]:
        """The K Euler times t_k = k/K, each shared by the batch: K conditions of (D,) vectors,
        computed in one batched pass (a plan then spends nothing on time embedding)."""
        blocks, final = self._modulation(time_grid(steps, device))  # (K, nb, 9, D), (K, 2, D)
        K, nb, _, D = blocks.shape
        vecs, fin = blocks.reshape(-1, D).unbind(0), final.reshape(-1, D).unbind(0)
        per_step = nb * N_MOD
        return [TimeCondition([vecs[k * per_step + i * N_MOD:k * per_step + (i + 1) * N_MOD]
                               for i in range(nb)], fin[2 * k:2 * k + 2]) for k in range(K)]

    def velocity(self, x: torch.Tensor, cond: TimeCondition, plan: PlanContext) -> torch.Tensor:
        """x (B, S, H, 2) normalised states -> velocity (B, S, H, 2).

        `cond` holds one time per row (B*S rows) or one shared time; S states share a context.
        """
        B, S, H, _ = x.shape
        h = self.in_proj(x.reshape(B * S * H, 2))  # (B*S*H, D) token rows
        for i, (blk, mods) in enumerate(zip(self.blocks, cond.blocks, strict=True)):
            # without reuse (the comparison baseline) each block projects, uses, drops its K/V
            kv = plan.kv[i] if plan.kv is not None else blk.project_kv(plan.tokens)
            h = blk(h, H, mods, kv, plan.attn_mask, self.rope)  # (B*S*H, D)
        shift, scale = cond.final
        return self.out_proj(modulated_norm(h, shift, scale)).view(B, S, H, 2)  # (B, S, H, 2)

    def velocity_at(self, x: torch.Tensor, t: torch.Tensor | float,
                    plan: PlanContext) -> torch.Tensor:
        """v(x, t) for x (B, H, 2) at one time t shared by the batch -> (B, H, 2)."""
        t = torch.as_tensor(t, dtype=torch.float32, device=x.device).reshape(1)
        t = t.expand(x.shape[0])  # (B,)
        return self.velocity(x[:, None], self.condition(t), plan)[:, 0]  # (B, H, 2)

    # --- training ---

    def train_time(self, B: int, generator: torch.Generator | None,
                   device: torch.device) -> torch.Tensor:
        n = self.cfg.train_time_steps
        if n == 0:
            return torch.rand(B, generator=generator, device=device)  # (B,) U[0, 1)
        k = torch.randint(0, n, (B,), generator=generator, device=device)
        return k.float() / n  # (B,) on the grid {0, 1/n, .., (n-1)/n}

    def loss(self, batch: dict, generator: torch.Generator | None = None) -> dict:
        """{"loss", "flow", ["map_recon"]}: flow-matching MSE in normalised units (+ aux)."""
        ctx = self.encode(batch)  # validates the batch
        x1 = self.target(batch)  # (B, H, 2) data
        plan = self.plan_from_context(ctx.tokens, ctx.mask, reuse_kv=True)
        B = x1.shape[0]
        x0 = torch.randn(x1.shape, generator=generator, device=x1.device)  # (B, H, 2) noise
        t = self.train_time(B, generator, x1.device)  # (B,)
        x_t, v_target = interpolate(x0, x1, t)  # (B, H, 2) each
        v = self.velocity(x_t[:, None], self.condition(t), plan)[:, 0]  # (B, H, 2)
        losses = {"flow": F.mse_loss(v, v_target), **self.aux_losses(ctx, batch)}
        losses["loss"] = sum(losses.values())
        return losses

    # --- inference ---

    def _step_velocity(self, plan: PlanContext, steps: int):
        """v(x, t_k) at grid step k; the time conditioning of all steps is computed once."""
        conds = self.grid_conditions(steps, plan.tokens.device)
        return lambda x, k: self.velocity(x[:, None], conds[k], plan)[:, 0]  # (B, H, 2)

    def _noise(self, plan: PlanContext, generator: torch.Generator | None) -> torch.Tensor:
        B = plan.tokens.shape[0]
        return torch.randn((B, self.cfg.horizon, 2), generator=generator,
                           device=plan.tokens.device)  # (B, H, 2)

    def sample(self, batch: dict, steps: int | None = None,
               generator: torch.Generator | None = None, reuse_kv: bool = True,
               noise: torch.Tensor | None = None, context: Context | None = None) -> torch.Tensor:
        """Euler-integrate `steps` (default cfg.sample_steps) -> (B, H, 2) displacements, m.

        `noise`: the starting state x_0 (B, H, 2) in normalised units, instead of drawing
        it from `generator`; a caller whose samples each have their own generator (one
        per ego of a batched gym step) draws each row from its own. `context`: the
        batch's `encode(batch)`, when the caller already computed it (a noise policy
        that reads the context to choose `noise`), so the batch is not encoded twice.

        Runs under torch.inference_mode; the result is cloned out of it, so it is an
        ordinary tensor.
        """
        steps = check_steps(self.cfg.sample_steps if steps is None else steps)
        with torch.inference_mode():
            plan = self.plan_context(batch, reuse_kv, context)
            if noise is None:
                x0 = self._noise(plan, generator)
            else:
                B = plan.tokens.shape[0]
                if tuple(noise.shape) != (B, self.cfg.horizon, 2):
                    raise ValueError(f"noise must be (B={B}, {self.cfg.horizon}, 2), got {tuple(noise.shape)}")
                x0 = noise.to(device=plan.tokens.device, dtype=torch.float32)
            x1 = euler(self._step_velocity(plan, steps), x0, steps)
            disp = self.normalizer.denormalize(x1)  # (B, H, 2)
        return disp.clone()

    def sample_stochastic(self, batch: dict, noise_std: float | torch.Tensor,
                          steps: int | None = None,
                          generator: torch.Generator | None = None) -> StochasticPlan:
        """Noisy Euler chain with its exact log-probability (sampling.py); for RL rollouts.

        No gradients; re-score the returned chain with `chain_log_prob` to get them.
        """
        steps = check_steps(self.cfg.sample_steps if steps is None else steps)
        with torch.inference_mode():
            plan = self.plan_context(batch)
            chain, step_lp = stochastic_euler(self._step_velocity(plan, steps),
                                              self._noise(plan, generator), steps, noise_std,
                                              generator)  # (B, K+1, H, 2), (B, K+1)
            disp = self.normalizer.denormalize(chain[:, -1])  # (B, H, 2)
        chain, step_lp = chain.clone(), step_lp.clone()
        return StochasticPlan(disp.clone(), chain, step_lp.sum(dim=1), step_lp)

    def chain_log_prob(self, batch: dict, chain: torch.Tensor,
                       noise_std: float | torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Re-score a stored chain (B, K+1, H, 2) in one batched pass, with gradients.

        Returns log_prob (B,) and step_log_prob (B, K+1); K = chain.shape[1] - 1 steps.
        """
        plan = self.plan_context(batch)

        def all_steps(x: torch.Tensor) -> torch.Tensor:  # x (B, K, H, 2), state k at t_k
            B, K = x.shape[:2]
            t = time_grid(K, x.device).repeat(B)  # (B*K,), row b*K + k is at t_k
            return self.velocity(x, self.condition(t), plan)  # (B, K, H, 2)

        step_lp = chain_log_prob(all_steps, chain, noise_std)  # (B, K+1)
        return step_lp.sum(dim=1), step_lp
