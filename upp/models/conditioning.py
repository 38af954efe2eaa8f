"""Goal conditioning: what the goal is (prompt vector, goal image, nothing), its null value for
classifier-free guidance, and the training-time null-goal dropout.

A conditioner maps the batch's goal input to a goal feature ``g`` of ``dim`` numbers. The policy
feeds that *same* ``g`` to every place the goal enters the network (each observation token and the
denoiser's AdaLN), so replacing the input by its null value here replaces it everywhere.

Null goals (docs/conventions.md): prompt -> the null goal vector (one-hot ``null``, zeros elsewhere);
goal image -> an all-zero image through the shared image encoder.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor, nn

from upp import keys
from upp.models.image_encoder import ImageEncoder
from upp.prompt import GOAL_DIM, null_goal


class GoalConditioner(nn.Module):
    """Base class. ``forward(batch, force_drop)`` -> ``(B, dim)`` goal features, where rows with
    ``force_drop`` True (or, in training without ``force_drop``, a random fraction
    ``dropout_prob``) use the null goal. ``cfg_pair(batch)`` -> ``(2B, dim)``: the conditional
    rows then the null rows, for one batched guided pass."""

    name: str = ""
    input_keys: tuple[str, ...] = ()

    def __init__(self, dropout_prob: float = 0.1) -> None:
        super().__init__()
        if not 0.0 <= dropout_prob < 1.0:
            raise ValueError(f"dropout_prob must be in [0, 1), got {dropout_prob}")
        self.dropout_prob = float(dropout_prob)

    @property
    def dim(self) -> int:
        raise NotImplementedError

    def drop_mask(self, batch_size: int, device: torch.device, force_drop: Tensor | None = None) -> Tensor:
        """(B,) bool: which rows get the null goal."""
        if force_drop is not None:
            if force_drop.shape != (batch_size,):
                raise ValueError(f"force_drop must have shape ({batch_size},), got {tuple(force_drop.shape)}")
            return force_drop.to(device=device, dtype=torch.bool)
        if self.training and self.dropout_prob > 0:
            return torch.rand(batch_size, device=device) < self.dropout_prob
        return torch.zeros(batch_size, dtype=torch.bool, device=device)

    def forward(self, batch: Mapping[str, Tensor], force_drop: Tensor | None = None) -> Tensor:
        raise NotImplementedError

    def cfg_pair(self, batch: Mapping[str, Tensor]) -> Tensor:
        raise NotImplementedError


class PromptConditioner(GoalConditioner):
    """The 8-D prompt goal vector (docs/conventions.md, Goal vector), used as is (``dim == 8``)."""

    name = "prompt"
    input_keys = (keys.GOAL,)

    def __init__(self, dropout_prob: float = 0.1, image_encoder: ImageEncoder | None = None) -> None:
        # image_encoder: accepted so every conditioner has one constructor signature; unused.
        super().__init__(dropout_prob)
        self.register_buffer("null", torch.from_numpy(null_goal()), persistent=False)  # (8,)

    @property
    def dim(self) -> int:
        return GOAL_DIM

    def _goal(self, batch: Mapping[str, Tensor]) -> Tensor:
        goal = batch[keys.GOAL]
        if goal.dim() != 2 or goal.shape[-1] != GOAL_DIM:
            raise ValueError(f"{keys.GOAL!r} must be (B, {GOAL_DIM}), got {tuple(goal.shape)}")
        return goal.to(self.null.device, torch.float32)

    def forward(self, batch: Mapping[str, Tensor], force_drop: Tensor | None = None) -> Tensor:
        goal = self._goal(batch)
        drop = self.drop_mask(goal.shape[0], goal.device, force_drop)
        return torch.where(drop[:, None], self.null, goal)  # (B, 8)

    def cfg_pair(self, batch: Mapping[str, Tensor]) -> Tensor:
        goal = self._goal(batch)
        return torch.cat([goal, self.null.expand_as(goal)])  # (2B, 8)


class GoalImageConditioner(GoalConditioner):
    """The goal image through the policy's (shared) image encoder; the null goal is an all-zero image."""

    name = "goal_image"
    input_keys = (keys.GOAL_IMAGE,)

    def __init__(self, dropout_prob: float = 0.1, image_encoder: ImageEncoder | None = None) -> None:
        super().__init__(dropout_prob)
        if image_encoder is None:
            raise ValueError(
                "goal_image conditioning encodes the goal with the policy's image backbone, but the "
                "encoder has none (use an image encoder such as resnet34 or small_cnn, or conditioning=prompt)"
            )
        # A plain attribute list keeps the shared encoder out of this module's parameters/state_dict
        # (it is owned, trained and saved by the observation encoder).
        self._shared = [image_encoder]

    @property
    def image_encoder(self) -> ImageEncoder:
        return self._shared[0]

    @property
    def dim(self) -> int:
        return self.image_encoder.out_dim

    def _images(self, batch: Mapping[str, Tensor]) -> Tensor:
        images = batch[keys.GOAL_IMAGE]
        if images.dim() != 4 or images.shape[1] != 3 or images.dtype != torch.uint8:
            raise ValueError(
                f"{keys.GOAL_IMAGE!r} must be uint8 (B, 3, H, W), got {images.dtype} {tuple(images.shape)}"
            )
        return images

    def forward(self, batch: Mapping[str, Tensor], force_drop: Tensor | None = None) -> Tensor:
        images = self._images(batch)
        drop = self.drop_mask(images.shape[0], images.device, force_drop)
        images = torch.where(drop[:, None, None, None], torch.zeros_like(images), images)
        return self.image_encoder(images)  # (B, 2K)

    def cfg_pair(self, batch: Mapping[str, Tensor]) -> Tensor:
        images = self._images(batch)
        # The null image is the same for every row: encode it once and broadcast.
        both = torch.cat([images, torch.zeros_like(images[:1])])  # (B + 1, 3, H, W)
        features = self.image_encoder(both)  # (B + 1, 2K)
        cond, null = features[:-1], features[-1:]
        return torch.cat([cond, null.expand_as(cond)])  # (2B, 2K)


class NoConditioner(GoalConditioner):
    """No goal (``dim == 0``): an unconditional policy; guidance does not apply."""

    name = "none"
    input_keys = ()

    def __init__(self, dropout_prob: float = 0.0, image_encoder: ImageEncoder | None = None) -> None:
        super().__init__(dropout_prob)
        self.register_buffer("anchor", torch.zeros(0), persistent=False)  # tracks the device

    @property
    def dim(self) -> int:
        return 0

    def forward(self, batch: Mapping[str, Tensor], force_drop: Tensor | None = None) -> Tensor:
        b = next(iter(v for v in batch.values() if isinstance(v, Tensor))).shape[0]
        return self.anchor.new_zeros(b, 0)

    def cfg_pair(self, batch: Mapping[str, Tensor]) -> Tensor:
        raise RuntimeError("conditioning='none' has no goal to guide with (set cfg_scale=1)")
