"""What the policy and the exporter read from a perception encoder: one explicit interface.

A perception encoder turns the per-step observation window into features for the observation
transformer. :class:`PerceptionEncoder` names everything the policy relies on: which batch keys it
reads, its feature size, whether it owns an image encoder (shared with a goal-image conditioner),
how it wants object poses and the EE state, whether it reads the goal, and how to make valid
example inputs for raw inputs it reads (export traces with them). Encoders subclass it and
override what differs; nothing probes for attributes.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor, nn


class PerceptionEncoder(nn.Module):
    """Base of upp's perception encoders (images or object poses -> features)."""

    image_encoder: nn.Module | None
    """The image encoder it owns, or None; a goal-image conditioner shares it. Set by every
    subclass (an instance attribute for a module: a class-level default would shadow it)."""
    normalizes_env_state: bool = True
    """The policy min-max normalizes ``ENV_STATE`` before ``forward`` (False: robot units)."""
    reads_raw_state: bool = False
    """The policy also passes ``keys.STATE_RAW`` (the EE state in robot units)."""
    reads_goal: bool = False
    """``forward(batch, goal)`` also takes the goal after the null-goal substitution."""

    @property
    def input_keys(self) -> tuple[str, ...]:
        """The per-step batch keys ``forward`` reads (the policy's observation keys besides STATE)."""
        raise NotImplementedError

    @property
    def episode_keys(self) -> tuple[str, ...]:
        """Per-episode batch keys ``forward`` also reads, each ``(B, ...)`` and fixed over an episode
        (``keys.EPISODE_START_SOURCES``: the first value of a per-step key); none by default."""
        return ()

    @property
    def out_dim(self) -> int:
        """Feature size per step (per token for token layouts)."""
        raise NotImplementedError

    def example_raw_inputs(
        self, batch_size: int, n_obs_steps: int, generator: torch.Generator
    ) -> dict[str, Tensor]:
        """Valid example values ``(B, T_obs, ...)`` of the inputs it reads in robot units (not
        through a policy normalizer and not images): none by default."""
        return {}

    def forward(self, batch: Mapping[str, Tensor], *goal: Tensor | None) -> Tensor:  # pragma: no cover
        raise NotImplementedError
