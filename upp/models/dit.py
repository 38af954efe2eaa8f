"""DiT denoiser over the action chunk (paper, Network Architecture; after Peebles & Xie's DiT).

    actions (B, T_pred, 7) -> input MLP -> + position embedding
      -> N blocks, alternating self-attention over the T_pred action tokens and cross-attention to
         the observation tokens, each followed by an MLP; every sub-layer is AdaLN-Zero modulated by
         c = SinusoidalMLP(time) + MLP(g)
      -> final AdaLN + output MLP -> (B, T_pred, 7)

Block i is a self-attention block for even i and a cross-attention block for odd i ("N alternating
self-attention and cross-attention blocks"; paper N = 8: four of each).

Time: the objective passes a denoiser time in [0, 1] (flow matching: tau; diffusion: t / T_train).
The sinusoidal embedding reads ``time * time_scale`` with ``time_scale = 1000``: with frequencies
down to 1 / max_period, flow times 1e-3 apart still differ by ~1 rad in the fastest channels.

AdaLN-Zero: the modulation layers and the output projection start at zero, so every block starts
as the identity and the initial prediction is 0 (``initialize_weights``).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def modulate(x: Tensor, shift: Tensor, scale: Tensor) -> Tensor:
    """AdaLN: ``x (B, T, H) * (1 + scale (B, H)) + shift (B, H)``."""
    return x * (1 + scale.unsqueeze(1)) + shift.unsqueeze(1)


def mlp(in_dim: int, hidden_dim: int, out_dim: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(in_dim, hidden_dim), nn.GELU(approximate="tanh"), nn.Linear(hidden_dim, out_dim)
    )


# --------------------------------------------------------------------------- embedders
class TimestepEmbedder(nn.Module):
    """Denoiser time (B,) in [0, 1] -> sinusoidal features of ``time * time_scale`` -> MLP -> (B, H)."""

    def __init__(
        self,
        hidden_dim: int,
        frequency_dim: int = 256,
        time_scale: float = 1000.0,
        max_period: float = 10_000.0,
    ) -> None:
        super().__init__()
        if frequency_dim % 2:
            raise ValueError(f"frequency_dim must be even, got {frequency_dim}")
        self.time_scale = float(time_scale)
        half = frequency_dim // 2
        freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32) / half)
        self.register_buffer("freqs", freqs, persistent=False)  # (F/2,)
        self.mlp = nn.Sequential(
            nn.Linear(frequency_dim, hidden_dim), nn.SiLU(), nn.Linear(hidden_dim, hidden_dim)
        )

    def sinusoidal(self, time: Tensor) -> Tensor:
        """(B,) -> (B, frequency_dim) = [cos(s t f), sin(s t f)]."""
        args = (time.float() * self.time_scale)[:, None] * self.freqs[None, :]
        return torch.cat([torch.cos(args), torch.sin(args)], dim=-1)

    def forward(self, time: Tensor) -> Tensor:
        return self.mlp(self.sinusoidal(time))


# --------------------------------------------------------------------------- blocks
class Attention(nn.Module):
    """Multi-head attention of ``x`` over ``context`` (self-attention when context is x)."""

    def __init__(self, dim: int, num_heads: int, context_dim: int | None = None) -> None:
        super().__init__()
        if dim % num_heads:
            raise ValueError(f"hidden dim ({dim}) must be divisible by num_heads ({num_heads})")
        self.num_heads = num_heads
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(context_dim or dim, 2 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: Tensor, context: Tensor) -> Tensor:
        b, t, d = x.shape
        h = self.num_heads
        q = self.q(x).view(b, t, h, d // h).transpose(1, 2)  # (B, h, T, d/h)
        k, v = self.kv(context).view(b, context.shape[1], 2, h, d // h).permute(2, 0, 3, 1, 4)
        out = F.scaled_dot_product_attention(q, k, v)  # (B, h, T, d/h)
        return self.proj(out.transpose(1, 2).reshape(b, t, d))


class DiTBlock(nn.Module):
    """AdaLN-Zero block: (self- or cross-) attention then MLP, each with shift/scale/gate from c."""

    def __init__(self, dim: int, num_heads: int, mlp_ratio: float, cross: bool, context_dim: int) -> None:
        super().__init__()
        self.cross = cross
        self.norm1 = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        self.attn = Attention(dim, num_heads, context_dim if cross else None)
        self.norm2 = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        self.mlp = mlp(dim, int(dim * mlp_ratio), dim)
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(dim, 6 * dim))

    def forward(self, x: Tensor, c: Tensor, context: Tensor) -> Tensor:
        shift_a, scale_a, gate_a, shift_m, scale_m, gate_m = self.adaLN_modulation(c).chunk(6, dim=-1)
        h = modulate(self.norm1(x), shift_a, scale_a)
        x = x + gate_a.unsqueeze(1) * self.attn(h, context if self.cross else h)
        return x + gate_m.unsqueeze(1) * self.mlp(modulate(self.norm2(x), shift_m, scale_m))


class FinalLayer(nn.Module):
    """AdaLN (shift, scale) + output MLP to the action dimension."""

    def __init__(self, dim: int, out_dim: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(dim, 2 * dim))
        self.out = mlp(dim, dim, out_dim)

    def forward(self, x: Tensor, c: Tensor) -> Tensor:
        shift, scale = self.adaLN_modulation(c).chunk(2, dim=-1)
        return self.out(modulate(self.norm(x), shift, scale))


# --------------------------------------------------------------------------- model
class DiT(nn.Module):
    """Predicts the objective's target (velocity, noise or sample) for a noisy action chunk.

    Args:
        action_dim: 7 (EE pose).
        horizon: T_pred action tokens.
        obs_dim: width of the observation tokens (cross-attention keys/values).
        goal_dim: size of the goal feature g (0: no goal MLP).
        hidden_dim, depth, num_heads, mlp_ratio: size (paper: 512, 8, 8, 4).
        time_scale: multiplier of the [0, 1] time before the sinusoidal embedding.
    """

    def __init__(
        self,
        action_dim: int,
        horizon: int,
        obs_dim: int,
        goal_dim: int,
        hidden_dim: int = 512,
        depth: int = 8,
        num_heads: int = 8,
        mlp_ratio: float = 4.0,
        time_scale: float = 1000.0,
    ) -> None:
        super().__init__()
        if depth < 2:
            raise ValueError(
                f"depth must be >= 2 (at least one self- and one cross-attention block), got {depth}"
            )
        if min(action_dim, horizon, obs_dim, hidden_dim) <= 0 or goal_dim < 0:
            raise ValueError(
                "action_dim, horizon, obs_dim, hidden_dim must be positive and goal_dim >= 0, got "
                f"{(action_dim, horizon, obs_dim, hidden_dim, goal_dim)}"
            )
        self.action_dim, self.horizon, self.goal_dim = action_dim, horizon, goal_dim
        self.input_mlp = mlp(action_dim, hidden_dim, hidden_dim)
        self.pos_embedding = nn.Parameter(torch.zeros(1, horizon, hidden_dim))  # (1, T_pred, H)
        self.time_embedder = TimestepEmbedder(hidden_dim, time_scale=time_scale)
        self.goal_mlp = mlp(goal_dim, hidden_dim, hidden_dim) if goal_dim > 0 else None
        self.blocks = nn.ModuleList(
            DiTBlock(hidden_dim, num_heads, mlp_ratio, cross=i % 2 == 1, context_dim=obs_dim)
            for i in range(depth)
        )
        self.final_layer = FinalLayer(hidden_dim, action_dim)
        self.initialize_weights()

    def initialize_weights(self) -> None:
        """Xavier linears, small position embedding, and adaLN-Zero: modulation and output projection at 0."""
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)
        nn.init.trunc_normal_(self.pos_embedding, std=0.02)
        for embed in (self.time_embedder.mlp, self.goal_mlp):
            if embed is not None:
                nn.init.normal_(embed[0].weight, std=0.02)
                nn.init.normal_(embed[2].weight, std=0.02)
        for block in self.blocks:
            nn.init.zeros_(block.adaLN_modulation[-1].weight)
            nn.init.zeros_(block.adaLN_modulation[-1].bias)
        nn.init.zeros_(self.final_layer.adaLN_modulation[-1].weight)
        nn.init.zeros_(self.final_layer.adaLN_modulation[-1].bias)
        nn.init.zeros_(self.final_layer.out[-1].weight)
        nn.init.zeros_(self.final_layer.out[-1].bias)

    def condition(self, time: Tensor, goal: Tensor) -> Tensor:
        """The AdaLN condition c = embed(time) + MLP(g): (B, H)."""
        c = self.time_embedder(time)
        if self.goal_mlp is not None:
            c = c + self.goal_mlp(goal)
        return c

    def forward(self, x: Tensor, time: Tensor, obs_tokens: Tensor, goal: Tensor) -> Tensor:
        """x (B, T_pred, A), time (B,), obs_tokens (B, T_obs, obs_dim), goal (B, G) -> (B, T_pred, A)."""
        if x.shape[1:] != (self.horizon, self.action_dim):
            raise ValueError(f"x must be (B, {self.horizon}, {self.action_dim}), got {tuple(x.shape)}")
        c = self.condition(time, goal)  # (B, H)
        h = self.input_mlp(x) + self.pos_embedding  # (B, T_pred, H)
        for block in self.blocks:
            h = block(h, c, obs_tokens)
        return self.final_layer(h, c)  # (B, T_pred, A)
