"""Min-max normalization of low-dimensional features to [-1, 1], with statistics stored as buffers.

The statistics come from the training data (``stats[key]["min"]``, ``["max"]``) and travel in the
policy's ``state_dict`` (so in every checkpoint and in the TorchScript export); they are never
recomputed at deploy time.

Why a floor on the range: in planar pushing some dimensions are (nearly) constant, e.g. the EE
height and two quaternion components, and padded object slots of the environment state. Dividing
by their tiny range would blow numerical noise up to O(1) values the network must fit, and turn a
small network error into a large error in robot units. Ranges below ``min_range`` are widened to
``min_range`` around their midpoint, so a constant dimension maps to 0 and an output error of e
(normalized) costs at most ``e * min_range / 2`` in robot units.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from torch import Tensor, nn

from upp import keys

ACTION_FRAMES = ("absolute", "relative", "task")


class MinMaxNormalizer(nn.Module):
    """Maps ``x`` in ``[min, max]`` (per last-dim feature) to ``[-1, 1]`` and back.

    Args:
        dim: number of features (the last dimension of every input).
        min_range: floor on ``max - min`` (same units as the data, e.g. m, unitless quaternion).
        name: the batch key this normalizer serves (used in error messages only).
    """

    def __init__(self, dim: int, min_range: float = 1e-2, name: str = "") -> None:
        super().__init__()
        if dim <= 0:
            raise ValueError(f"dim must be positive, got {dim}")
        if not min_range > 0:
            raise ValueError(f"min_range must be > 0, got {min_range}")
        self.dim, self.min_range, self.name = dim, float(min_range), name
        self.register_buffer("center", torch.zeros(dim))  # (D,) midpoint of [min, max]
        self.register_buffer("half_range", torch.ones(dim))  # (D,) (max - min) / 2 after the floor
        self.register_buffer("is_set", torch.zeros((), dtype=torch.bool))
        self._verified = False  # host-side cache of `is_set`, so the check syncs once per instance

    def set_stats(self, stats: Mapping[str, Any]) -> None:
        """Store ``stats["min"]``, ``stats["max"]`` (shape ``(dim,)``, finite, max >= min)."""
        for k in ("min", "max"):
            if k not in stats:
                raise KeyError(
                    f"normalization stats for {self.name!r} need 'min' and 'max', got {list(stats)}"
                )
        lo = torch.as_tensor(stats["min"], dtype=torch.float32).reshape(-1)
        hi = torch.as_tensor(stats["max"], dtype=torch.float32).reshape(-1)
        if lo.shape != (self.dim,) or hi.shape != (self.dim,):
            raise ValueError(
                f"normalization stats for {self.name!r} must have shape ({self.dim},), "
                f"got min {tuple(lo.shape)} and max {tuple(hi.shape)}"
            )
        if not (torch.isfinite(lo).all() and torch.isfinite(hi).all()):
            raise ValueError(f"normalization stats for {self.name!r} must be finite, got min={lo} max={hi}")
        if (hi < lo).any():
            raise ValueError(f"normalization stats for {self.name!r} need max >= min, got min={lo} max={hi}")
        half = ((hi - lo) / 2).clamp_min(self.min_range / 2)
        with torch.no_grad():
            self.center.copy_((hi + lo) / 2)
            self.half_range.copy_(half)
            self.is_set.fill_(True)
        self._verified = True

    def _check(self) -> None:
        if self._verified:
            return
        if not bool(self.is_set):
            raise RuntimeError(
                f"normalization stats for {self.name!r} are not set: call Policy.set_normalization(stats) "
                "or load a checkpoint that has them"
            )
        self._verified = True

    def normalize(self, x: Tensor) -> Tensor:
        """Robot units -> [-1, 1] (values outside the data range map outside [-1, 1])."""
        self._check()
        if x.shape[-1] != self.dim:
            raise ValueError(
                f"{self.name!r} must have {self.dim} features in its last dim, got {tuple(x.shape)}"
            )
        return (x - self.center) / self.half_range

    def unnormalize(self, x: Tensor) -> Tensor:
        """[-1, 1] -> robot units (inverse of :meth:`normalize`)."""
        self._check()
        return x * self.half_range + self.center

    def _load_from_state_dict(self, state_dict: Any, prefix: str, *args: Any, **kwargs: Any) -> None:
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)
        self._verified = False  # re-read `is_set` from the loaded buffers on next use

    def extra_repr(self) -> str:
        return f"name={self.name!r}, dim={self.dim}, min_range={self.min_range}"


def relative_to_state(actions: Tensor, state_now: Tensor) -> Tensor:
    """Chunk-relative actions: ``actions (..., T, 7)`` with positions minus ``state_now (..., 7)``'s.

    Only the position moves into the current EE frame; the orientation stays absolute (pushing
    turns about the vertical axis only, and absolute yaw is what the env takes).
    """
    p = keys.POSITION_DIMS
    return torch.cat([actions[..., :p] - state_now[..., None, :p], actions[..., p:]], dim=-1)


def absolute_from_relative(actions: Tensor, state_now: Tensor) -> Tensor:
    """Inverse of :func:`relative_to_state`."""
    p = keys.POSITION_DIMS
    return torch.cat([actions[..., :p] + state_now[..., None, :p], actions[..., p:]], dim=-1)


def summary_stats(x: Tensor) -> dict[str, Tensor]:
    """``{min, max, mean, std}`` (float32, (D,)) of ``x`` (N, D), computed in float64."""
    x = x.double().reshape(-1, x.shape[-1])
    if x.shape[0] == 0:
        raise ValueError("summary stats need at least one row")
    return {
        "min": x.min(0).values.float(),
        "max": x.max(0).values.float(),
        "mean": x.mean(0).float(),
        "std": x.std(0, correction=0).float(),
    }
