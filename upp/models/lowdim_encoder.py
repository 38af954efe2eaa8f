"""Observation features from object poses instead of images: for fast CPU experiments and as an
ablation that removes perception from the problem."""

from __future__ import annotations

from collections.abc import Mapping

from torch import Tensor, nn

from upp import keys
from upp.models.encoder import PerceptionEncoder


class EnvStateEncoder(PerceptionEncoder):
    """Base of the encoders that read object poses (``ENV_STATE``) instead of images."""

    image_encoder = None  # no images: no shared backbone for goal images
    _out_dim: int

    @property
    def input_keys(self) -> tuple[str, ...]:
        return (keys.ENV_STATE,)

    @property
    def out_dim(self) -> int:
        return self._out_dim


class LowDimEncoder(EnvStateEncoder):
    """``ENV_STATE`` (already normalized by the policy) ``(B, T_obs, MAX_OBJECTS * 4)`` -> MLP ->
    ``(B, T_obs, out_dim)``.

    The padded-slot ``present`` flags are part of the input, so the MLP can ignore empty slots.
    """

    def __init__(self, hidden_dim: int = 256, out_dim: int = 128, in_dim: int = keys.ENV_STATE_DIM) -> None:
        super().__init__()
        if min(hidden_dim, out_dim, in_dim) <= 0:
            raise ValueError(
                f"hidden_dim, out_dim, in_dim must be positive, got {(hidden_dim, out_dim, in_dim)}"
            )
        self.in_dim, self._out_dim = in_dim, out_dim
        self.mlp = nn.Sequential(
            nn.Linear(in_dim, hidden_dim), nn.GELU(), nn.Linear(hidden_dim, out_dim), nn.LayerNorm(out_dim)
        )

    def forward(self, batch: Mapping[str, Tensor]) -> Tensor:
        return self.mlp(batch[keys.ENV_STATE])  # (B, T, out_dim)
