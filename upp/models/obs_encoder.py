"""Observation encoder: one token per observation step, then a Transformer encoder over the T_obs
tokens (paper, Network Architecture). Its outputs are the keys/values of the denoiser's
cross-attention blocks.

Perception may give one feature vector per step ``(B, T, F)`` (image keypoints) or a set of
tokens per step ``(B, T, N, F)`` (one per object, ``upp.models.object_encoder``); then every
(step, object) pair is a token and the output is ``(B, T * N, dim)``. The denoiser's
cross-attention takes any number of tokens."""

from __future__ import annotations

import torch
from torch import Tensor, nn


class ObservationEncoder(nn.Module):
    """``concat(features_t, state_t, g)`` -> Linear -> + learned step embedding -> Transformer.

    Args:
        feature_dim: per-step perception features (all cameras, or object poses).
        state_dim: proprioception q (normalized), 7.
        goal_dim: goal feature size (0 for no conditioning); g is repeated on every step.
        n_obs_steps: T_obs.
        dim: token width (the denoiser's cross-attention reads tokens of this width).
        num_layers, num_heads, mlp_ratio, dropout: the Transformer encoder (pre-norm, GELU).
    """

    def __init__(
        self,
        feature_dim: int,
        state_dim: int,
        goal_dim: int,
        n_obs_steps: int,
        dim: int = 512,
        num_layers: int = 2,
        num_heads: int = 8,
        mlp_ratio: float = 4.0,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        if dim % num_heads != 0:
            raise ValueError(f"dim ({dim}) must be divisible by num_heads ({num_heads})")
        if min(feature_dim + state_dim, n_obs_steps, num_layers) <= 0:
            raise ValueError(
                f"need feature_dim + state_dim, n_obs_steps, num_layers > 0, got "
                f"{feature_dim + state_dim}, {n_obs_steps}, {num_layers}"
            )
        self.dim, self.n_obs_steps, self.goal_dim = dim, n_obs_steps, goal_dim
        self.in_dim = feature_dim + state_dim + goal_dim
        self.input_proj = nn.Linear(self.in_dim, dim)
        self.step_embedding = nn.Parameter(torch.zeros(1, n_obs_steps, dim))  # (1, T_obs, dim)
        nn.init.trunc_normal_(self.step_embedding, std=0.02)
        layer = nn.TransformerEncoderLayer(
            dim,
            num_heads,
            int(dim * mlp_ratio),
            dropout,
            activation="gelu",
            batch_first=True,
            norm_first=True,
        )
        self.transformer = nn.TransformerEncoder(layer, num_layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(dim)

    def forward(self, features: Tensor, state: Tensor, goal: Tensor) -> Tensor:
        """features (B, T, F) or (B, T, N, F), state (B, T, 7), goal (B, G) -> tokens (B, T [* N], dim)."""
        if features.dim() not in (3, 4):
            raise ValueError(f"features must be (B, T, F) or (B, T, N, F), got {tuple(features.shape)}")
        b, t = features.shape[:2]
        if t != self.n_obs_steps:
            raise ValueError(f"expected {self.n_obs_steps} observation steps, got {t}")
        n = features.shape[2] if features.dim() == 4 else 1
        features = features.reshape(b, t, n, features.shape[-1])
        per_token = [
            features,
            state[:, :, None, :].expand(b, t, n, state.shape[-1]),
            goal[:, None, None, :].expand(b, t, n, goal.shape[-1]),
        ]
        x = self.input_proj(torch.cat(per_token, dim=-1)) + self.step_embedding[:, :, None, :]
        return self.norm(self.transformer(x.reshape(b, t * n, self.dim)))  # (B, T * N, dim)
