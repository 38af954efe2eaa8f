"""Crop augmentation that keeps the visual prompt on the same pixels.

The goal vector stores u1 (and u2 for displacement/grouping) normalized by the table image's
(width, height). Cropping that image to ``[left, left + cw) x [top, top + ch)`` moves a pixel u to
``u - (left, top)`` on a ``cw x ch`` image, so the normalized coordinate becomes
``(u_n * (W, H) - (left, top)) / (cw, ch)``. The singulation direction is a pixel-space unit
vector and a crop (a translation) leaves it unchanged; the null goal stays null.

Training: a random window per sample (the same for all T_obs frames of a camera; the goal image
shares the table camera's window). Evaluation: the centred window (Diffusion Policy's convention),
so the network always sees ``ratio * (H, W)`` images.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor, nn

from upp import keys
from upp.prompt import GOAL_SLOTS

_NULL = GOAL_SLOTS.index("null")
_SINGULATION = GOAL_SLOTS.index("singulation")


def crop_batched(images: Tensor, top: Tensor, left: Tensor, height: int, width: int) -> Tensor:
    """Crop ``images (B, ..., H, W)`` to ``(B, ..., height, width)`` at per-sample ``top``, ``left`` (B,)."""
    b, h, w = images.shape[0], images.shape[-2], images.shape[-1]
    flat = images.reshape(b, -1, h, w)  # (B, M, H, W)
    m = flat.shape[1]
    rows = top[:, None] + torch.arange(height, device=images.device)  # (B, height)
    cols = left[:, None] + torch.arange(width, device=images.device)  # (B, width)
    flat = flat.gather(2, rows[:, None, :, None].expand(b, m, height, w))
    flat = flat.gather(3, cols[:, None, None, :].expand(b, m, height, width))
    return flat.reshape(*images.shape[:-2], height, width)


def crop_goal_vector(
    goal: Tensor, top: Tensor, left: Tensor, image_hw: tuple[int, int], crop_hw: tuple[int, int]
) -> Tensor:
    """The goal vectors ``(B, 8)`` of prompts clicked on the full table image, re-expressed on the
    crop at ``top``, ``left`` ((B,) or scalars) of size ``crop_hw`` (returns a new tensor)."""
    (h, w), (ch, cw) = image_hw, crop_hw

    def move(u: Tensor) -> Tensor:  # (B, 2) normalized on the image -> normalized on the crop
        x = u[:, 0] * (w / cw) - left.to(u.dtype) / cw
        y = u[:, 1] * (h / ch) - top.to(u.dtype) / ch
        return torch.stack([x, y], dim=-1)

    is_null = goal[:, _NULL] > 0.5  # (B,)
    is_direction = goal[:, _SINGULATION] > 0.5  # (B,) slots 6:8 hold a direction, not a pixel
    u1 = torch.where(is_null[:, None], goal[:, 4:6], move(goal[:, 4:6]))
    moves_u2 = ~(is_null | is_direction)
    u2 = torch.where(moves_u2[:, None], move(goal[:, 6:8]), goal[:, 6:8])
    return torch.cat([goal[:, :4], u1, u2], dim=-1)  # (B, 8)


class PromptAwareCrop(nn.Module):
    """Crops every camera (and the goal image) to ``round(ratio * (H, W))`` and moves ``GOAL``.

    Args:
        ratio: crop side / image side, in (0, 1].
        cameras: camera keys to crop; the first is the table camera the prompt refers to.
    """

    def __init__(self, ratio: float, cameras: tuple[str, ...] = keys.CAMERAS) -> None:
        super().__init__()
        if not 0.0 < ratio <= 1.0:
            raise ValueError(f"crop ratio must be in (0, 1], got {ratio}")
        if keys.IMAGE_TABLE not in cameras:
            raise ValueError(
                f"the prompt refers to {keys.IMAGE_TABLE!r}, which must be among cameras {cameras}"
            )
        self.ratio, self.cameras = float(ratio), tuple(cameras)

    def crop_size(self, height: int, width: int) -> tuple[int, int]:
        return max(1, round(self.ratio * int(height))), max(1, round(self.ratio * int(width)))

    def _window(self, b: int, h: int, w: int, device: torch.device) -> tuple[Tensor, Tensor]:
        ch, cw = self.crop_size(h, w)
        if self.training:
            top = torch.randint(0, h - ch + 1, (b,), device=device)
            left = torch.randint(0, w - cw + 1, (b,), device=device)
        else:  # one window for all rows: scalars that broadcast (keeps exported batch size free)
            top = torch.full((), (int(h) - ch) // 2, device=device, dtype=torch.long)  # a fill, not a copy
            left = torch.full((), (int(w) - cw) // 2, device=device, dtype=torch.long)
        return top, left

    def forward(self, batch: Mapping[str, Tensor]) -> dict[str, Tensor]:
        """A new batch with cropped images and moved goal (the input is not modified)."""
        out = dict(batch)
        table = batch[keys.IMAGE_TABLE]  # (B, T, 3, H, W)
        b, (h, w) = table.shape[0], table.shape[-2:]
        ch, cw = self.crop_size(h, w)
        windows = {}
        for cam in self.cameras:
            img = batch[cam]
            windows[cam] = self._window(b, img.shape[-2], img.shape[-1], img.device)
            out[cam] = self._crop(img, *windows[cam])
        top, left = windows[keys.IMAGE_TABLE]
        if keys.GOAL_IMAGE in batch:
            out[keys.GOAL_IMAGE] = self._crop(batch[keys.GOAL_IMAGE], top, left)
        if keys.GOAL in batch:
            out[keys.GOAL] = crop_goal_vector(batch[keys.GOAL], top, left, (h, w), (ch, cw))
        return out

    def _crop(self, images: Tensor, top: Tensor, left: Tensor) -> Tensor:
        ch, cw = self.crop_size(images.shape[-2], images.shape[-1])
        if not self.training:  # same window for all samples: a plain slice
            t0, l0 = (int(images.shape[-2]) - ch) // 2, (int(images.shape[-1]) - cw) // 2
            return images[..., t0 : t0 + ch, l0 : l0 + cw]
        return crop_batched(images, top, left, ch, cw)

    def extra_repr(self) -> str:
        return f"ratio={self.ratio}"
