"""Convolutional trunks that turn an image into a feature map: torchvision ResNets without their
head, and a small CNN for CPU work.

Pretrained weights are never downloaded. ``weights="imagenet"`` looks for the torchvision ImageNet
checkpoint at ``weights_path`` or, when that is None, in the local torch hub cache
(``$TORCH_HOME/hub/checkpoints/<torchvision file name>``). What was used is recorded in
``weights_source`` ("none", "file:<path>" or "hub_cache:<path>") so the run can log it. Without
pretrained weights every BatchNorm becomes a GroupNorm (batch statistics of small, correlated
robot batches make BatchNorm a poor fit; Diffusion Policy does the same).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
import torchvision
from torch import Tensor, nn

log = logging.getLogger(__name__)

_RESNETS = {
    "resnet18": (torchvision.models.resnet18, torchvision.models.ResNet18_Weights.IMAGENET1K_V1, 512),
    "resnet34": (torchvision.models.resnet34, torchvision.models.ResNet34_Weights.IMAGENET1K_V1, 512),
}
WEIGHT_CHOICES = (None, "imagenet")
NORM_CHOICES = ("auto", "batch", "group")


def batchnorm_to_groupnorm(module: nn.Module, channels_per_group: int = 16) -> nn.Module:
    """Replace every ``BatchNorm2d`` in ``module`` (in place) by a ``GroupNorm`` with
    ``num_channels // channels_per_group`` groups; returns ``module``."""
    for name, child in module.named_children():
        if isinstance(child, nn.BatchNorm2d):
            groups = max(1, child.num_features // channels_per_group)
            setattr(module, name, nn.GroupNorm(groups, child.num_features))
        else:
            batchnorm_to_groupnorm(child, channels_per_group)
    return module


def resolve_weights_file(arch: str, weights_path: str | None) -> Path:
    """The local checkpoint file for ``arch``'s ImageNet weights (never downloads)."""
    if weights_path is not None:
        return Path(weights_path).expanduser()
    url = _RESNETS[arch][1].url
    return Path(torch.hub.get_dir()) / "checkpoints" / url.rsplit("/", 1)[-1]


class ResNetTrunk(nn.Module):
    """A torchvision ResNet without average pooling and classifier: (N, 3, H, W) -> (N, 512, H/32, W/32).

    Args:
        arch: "resnet18" or "resnet34".
        weights: None (random init, GroupNorm) or "imagenet" (local file or hub cache only).
        weights_path: explicit checkpoint file; None means the torch hub cache.
        weights_required: with ``weights="imagenet"``, raise when the file is missing instead of
            falling back to random init (with a warning and ``weights_source == "none"``).
        norm: "auto" (BatchNorm with pretrained weights, GroupNorm without), "batch" or "group".
            Rebuilding a trained policy on a machine without the ImageNet file needs the norm it
            was trained with: pass ``norm`` explicitly there (``Policy.describe()`` records it).
    """

    def __init__(
        self,
        arch: str = "resnet34",
        weights: str | None = None,
        weights_path: str | None = None,
        weights_required: bool = False,
        norm: str = "auto",
    ) -> None:
        super().__init__()
        if arch not in _RESNETS:
            raise ValueError(f"arch must be one of {sorted(_RESNETS)}, got {arch!r}")
        if weights not in WEIGHT_CHOICES:
            raise ValueError(f"weights must be one of {list(WEIGHT_CHOICES)}, got {weights!r}")
        if norm not in NORM_CHOICES:
            raise ValueError(f"norm must be one of {list(NORM_CHOICES)}, got {norm!r}")
        build, _, self.out_channels = _RESNETS[arch]
        net = build(weights=None)
        self.weights_source = "none"
        if weights == "imagenet":
            path = resolve_weights_file(arch, weights_path)
            if path.is_file():
                net.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))
                self.weights_source = f"{'file' if weights_path else 'hub_cache'}:{path}"
            elif weights_required:
                raise FileNotFoundError(
                    f"ImageNet weights for {arch} not found at {path} (nothing is downloaded); place the "
                    "torchvision checkpoint there, set weights_path, or set weights=null"
                )
            else:
                log.warning(
                    "ImageNet weights for %s not found at %s: using random init + GroupNorm", arch, path
                )
        self.pretrained = self.weights_source != "none"
        self.norm = norm if norm != "auto" else ("batch" if self.pretrained else "group")
        if self.norm == "group":
            batchnorm_to_groupnorm(net)
        self.body = nn.Sequential(*list(net.children())[:-2])  # drop avgpool and fc

    def _load_from_state_dict(self, state_dict: Any, prefix: str, *args: Any, **kwargs: Any) -> None:
        has_bn_stats = any(k.startswith(prefix) and k.endswith("running_mean") for k in state_dict)
        if any(k.startswith(prefix) for k in state_dict) and has_bn_stats != (self.norm == "batch"):
            saved = "batch" if has_bn_stats else "group"
            raise RuntimeError(
                f"the checkpoint's {prefix or 'trunk'} uses {saved} norm but this trunk was built with "
                f"{self.norm} norm (weights_source={self.weights_source!r}); rebuild it with norm={saved!r}"
            )
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def forward(self, x: Tensor) -> Tensor:
        return self.body(x)  # (N, 512, H/32, W/32)


class SmallCNN(nn.Module):
    """Stride-2 conv stages with GroupNorm + ReLU, for CPU runs: (N, 3, H, W) -> (N, C, H/2^S, W/2^S).

    Args:
        channels: output channels of each stage (each stage halves the resolution).
        convs_per_stage: 3x3 convs per stage (the first has stride 2).
        groups: GroupNorm groups per stage (1 when it does not divide the channels).
    """

    def __init__(
        self, channels: Sequence[int] = (16, 32, 64, 128), convs_per_stage: int = 1, groups: int = 8
    ) -> None:
        super().__init__()
        channels = [int(c) for c in channels]
        if not channels or min(channels) <= 0:
            raise ValueError(f"channels must be a non-empty list of positive ints, got {channels}")
        if convs_per_stage < 1:
            raise ValueError(f"convs_per_stage must be >= 1, got {convs_per_stage}")
        layers: list[nn.Module] = []
        c_in = 3
        for c in channels:
            g = groups if c % groups == 0 else 1
            for i in range(convs_per_stage):
                layers += [
                    nn.Conv2d(c_in if i == 0 else c, c, 3, stride=2 if i == 0 else 1, padding=1),
                    nn.GroupNorm(g, c),
                    nn.ReLU(inplace=True),
                ]
            c_in = c
        self.body = nn.Sequential(*layers)
        self.out_channels = channels[-1]
        self.weights_source = "none"
        self.pretrained = False
        self.norm = "group"

    def forward(self, x: Tensor) -> Tensor:
        return self.body(x)
