"""What every training objective provides, and the masked regression loss they share.

An objective turns clean (normalized) action chunks into a training example for the denoiser,
and integrates a model function from noise to actions at inference. The model function is any
callable ``(x (B, T, D), time (B,)) -> prediction (B, T, D)`` (the policy's denoiser, possibly
wrapped with classifier-free guidance), so solvers are testable with analytic fields.

"Denoiser time" is always a float in [0, 1] handed to the network; each objective says what it
means (flow matching: tau, 0 = noise, 1 = data; diffusion: t / T_train, 0 = data).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor, nn

ModelFn = Callable[[Tensor, Tensor], Tensor]
"""``(x (B, T, D), time (B,)) -> prediction (B, T, D)``."""


@dataclass(frozen=True)
class TrainingExample:
    """One denoising regression problem: feed ``noisy`` at ``time``, regress ``target``."""

    noisy: Tensor  # (B, T, D) network input
    time: Tensor  # (B,) denoiser time in [0, 1]
    target: Tensor  # (B, T, D) regression target
    noise: Tensor  # (B, T, D) the Gaussian sample used


class Objective(nn.Module):
    """Interface: ``training_example``, ``sample`` and ``default_num_steps``."""

    name: str = ""
    default_num_steps: int = 1

    def training_example(
        self, actions: Tensor, noise: Tensor | None = None, time: Tensor | None = None
    ) -> TrainingExample:
        raise NotImplementedError

    def sample(self, model_fn: ModelFn, noise: Tensor, num_steps: int | None = None) -> Tensor:
        raise NotImplementedError


def masked_mse(pred: Tensor, target: Tensor, is_pad: Tensor | None = None) -> Tensor:
    """Mean squared error over the non-padded time steps: pred, target (B, T, D), is_pad (B, T) bool.

    Padded steps (the window ran past the episode's end) carry copies of the last action, not
    demonstrations, so they are excluded rather than fitted.
    """
    if pred.shape != target.shape:
        raise ValueError(f"pred and target shapes differ: {tuple(pred.shape)} vs {tuple(target.shape)}")
    err = (pred.float() - target.float()).pow(2)  # (B, T, D)
    if is_pad is None:
        return err.mean()
    if is_pad.shape != pred.shape[:2]:
        raise ValueError(f"is_pad must be (B, T) = {tuple(pred.shape[:2])}, got {tuple(is_pad.shape)}")
    valid = (~is_pad.to(torch.bool)).to(err.dtype)[..., None]  # (B, T, 1)
    return (err * valid).sum() / (valid.sum() * pred.shape[-1]).clamp_min(1.0)


def check_noise(noise: Tensor | None, like: Tensor) -> Tensor:
    """``noise`` (validated to match ``like``) or a fresh standard normal sample."""
    if noise is None:
        return torch.randn_like(like)
    if noise.shape != like.shape:
        raise ValueError(f"noise must have shape {tuple(like.shape)}, got {tuple(noise.shape)}")
    return noise.to(like)
