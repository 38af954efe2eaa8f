"""Image features for the policy: uint8 images -> one backbone (shared by all cameras and the goal
image) -> spatial-softmax keypoints.

Spatial softmax (Levine et al. 2016; Diffusion Policy) turns each of K learned heat maps into the
expected (x, y) image coordinate in [-1, 1], so the feature of an image is 2K numbers that keep
*where* things are, which is what pushing needs (and what a visual prompt refers to).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torch import Tensor, nn

from upp import keys
from upp.models.encoder import PerceptionEncoder

_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)


class SpatialSoftmax(nn.Module):
    """(N, C, h, w) feature map -> (N, 2K) expected keypoint coordinates in [-1, 1] (x right, y down)."""

    def __init__(self, in_channels: int, num_keypoints: int = 32) -> None:
        super().__init__()
        if num_keypoints <= 0:
            raise ValueError(f"num_keypoints must be positive, got {num_keypoints}")
        self.num_keypoints = num_keypoints
        self.heatmap = nn.Conv2d(in_channels, num_keypoints, kernel_size=1)

    @property
    def out_dim(self) -> int:
        return 2 * self.num_keypoints

    def forward(self, feature_map: Tensor) -> Tensor:
        n, _, h, w = feature_map.shape
        logits = self.heatmap(feature_map).flatten(2)  # (N, K, h*w)
        attention = logits.float().softmax(dim=-1)
        ys = torch.linspace(-1.0, 1.0, h, device=feature_map.device)
        xs = torch.linspace(-1.0, 1.0, w, device=feature_map.device)
        grid_y, grid_x = torch.meshgrid(ys, xs, indexing="ij")
        grid = torch.stack([grid_x.reshape(-1), grid_y.reshape(-1)], dim=-1)  # (h*w, 2)
        keypoints = attention @ grid  # (N, K, 2)
        return keypoints.reshape(n, -1).to(feature_map.dtype)  # (N, 2K)


class ImageEncoder(nn.Module):
    """uint8 images ``(..., 3, H, W)`` -> features ``(..., out_dim)``.

    Pixels are scaled to [0, 1] on the module's device, then standardized with the ImageNet
    statistics when the trunk is pretrained (what its weights expect) or mapped to [-1, 1] otherwise.

    Args:
        trunk: a conv net ``(N, 3, H, W) -> (N, C, h, w)`` exposing ``out_channels``,
            ``pretrained`` and ``weights_source`` (see :mod:`upp.models.backbones`).
        num_keypoints: K of the spatial softmax; ``out_dim == 2K``.
    """

    def __init__(self, trunk: nn.Module, num_keypoints: int = 32) -> None:
        super().__init__()
        self.trunk = trunk
        self.pool = SpatialSoftmax(int(trunk.out_channels), num_keypoints)
        pretrained = bool(getattr(trunk, "pretrained", False))
        mean = _IMAGENET_MEAN if pretrained else (0.5, 0.5, 0.5)
        std = _IMAGENET_STD if pretrained else (0.5, 0.5, 0.5)
        self.register_buffer("mean", torch.tensor(mean).view(3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(std).view(3, 1, 1), persistent=False)

    @property
    def out_dim(self) -> int:
        return self.pool.out_dim

    @property
    def weights_source(self) -> str:
        return str(getattr(self.trunk, "weights_source", "none"))

    def forward(self, images: Tensor) -> Tensor:
        if images.dtype != torch.uint8 or images.dim() < 4 or images.shape[-3] != 3:
            raise ValueError(f"images must be uint8 (..., 3, H, W), got {images.dtype} {tuple(images.shape)}")
        lead, (h, w) = images.shape[:-3], images.shape[-2:]
        x = images.reshape(-1, 3, h, w).to(self.mean.device, non_blocking=True)
        x = (x.float() / 255.0 - self.mean) / self.std  # (N, 3, H, W)
        return self.pool(self.trunk(x)).reshape(*lead, self.out_dim)  # (..., 2K)


class CameraEncoder(PerceptionEncoder):
    """Per-step features of all cameras through one shared :class:`ImageEncoder` (paper: one
    ResNet34 for the table and wrist cameras): batch -> ``(B, T_obs, len(cameras) * 2K)``.

    Args:
        backbone: the conv trunk (``upp.models.backbones``).
        num_keypoints: spatial-softmax keypoints per image.
        cameras: batch keys of the camera images, in feature order.
    """

    def __init__(
        self, backbone: nn.Module, num_keypoints: int = 32, cameras: Sequence[str] = keys.CAMERAS
    ) -> None:
        super().__init__()
        if not cameras:
            raise ValueError("cameras must name at least one image key")
        self.cameras = tuple(cameras)
        self.image_encoder = ImageEncoder(backbone, num_keypoints)

    @property
    def input_keys(self) -> tuple[str, ...]:
        return self.cameras

    @property
    def out_dim(self) -> int:
        return len(self.cameras) * self.image_encoder.out_dim

    def forward(self, batch: Mapping[str, Tensor]) -> Tensor:
        images = [batch[k] for k in self.cameras]  # each (B, T, 3, H, W)
        shapes = {tuple(int(s) for s in x.shape) for x in images}
        if len(shapes) != 1:
            raise ValueError(
                "all cameras must share one shape (they share one backbone pass), got "
                + ", ".join(f"{k}: {tuple(x.shape)}" for k, x in zip(self.cameras, images, strict=True))
            )
        stacked = torch.stack(images, dim=2)  # (B, T, n_cams, 3, H, W)
        features = self.image_encoder(stacked)  # (B, T, n_cams, 2K)
        return features.flatten(2)  # (B, T, n_cams * 2K)
