"""Classifier-free guidance (Ho & Salimans), the convention of docs/conventions.md:

    v = gamma * v(g) + (1 - gamma) * v(null);   gamma = 1 is the plain conditional field.

The conditional and null predictions come from *one* network call on a batch of 2B rows
(conditional rows first), never from two calls.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from upp.objectives.base import ModelFn


def combine_guidance(cond: Tensor, null: Tensor, scale: float) -> Tensor:
    """``scale * cond + (1 - scale) * null``."""
    return null + scale * (cond - null) if scale != 1.0 else cond


def guided_model_fn(paired_fn: Callable[[Tensor, Tensor], Tensor], scale: float) -> ModelFn:
    """Wrap ``paired_fn(x (2B, ...), time (2B,)) -> (2B, ...)``, whose first B rows are conditioned
    on g and last B rows on the null goal, into a guided ``(x (B, ...), time (B,)) -> (B, ...)``."""

    def model_fn(x: Tensor, time: Tensor) -> Tensor:
        out = paired_fn(torch.cat([x, x]), torch.cat([time, time]))  # (2B, ...)
        cond, null = out.chunk(2)
        return combine_guidance(cond, null, scale)

    return model_fn
