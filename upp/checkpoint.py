"""Atomic checkpoint writes: a crash mid-save never leaves a truncated ``.ckpt`` behind."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch
from lightning.fabric.plugins import TorchCheckpointIO

from upp.fileio import atomic_path


def atomic_torch_save(obj: Any, path: str | os.PathLike) -> None:
    """``torch.save`` to a temporary file in the same folder, fsync, then rename over ``path``."""
    with atomic_path(path) as tmp:
        torch.save(obj, tmp)


class AtomicCheckpointIO(TorchCheckpointIO):
    """Lightning checkpoint plugin whose saves are atomic (see :func:`atomic_torch_save`)."""

    def save_checkpoint(
        self, checkpoint: dict[str, Any], path: Any, storage_options: Any | None = None
    ) -> None:
        if storage_options is not None:
            raise TypeError(f"AtomicCheckpointIO takes no storage_options, got {storage_options!r}")
        atomic_torch_save(checkpoint, path)


def load_policy(
    path: str | os.PathLike, use_ema: bool = True, map_location: str | torch.device = "cpu"
) -> tuple[torch.nn.Module, dict[str, Any]]:
    """Rebuild the policy saved in a ``upp-train`` checkpoint: ``(policy, run_config)``.

    The policy is built from the run config stored in the checkpoint and loaded with the EMA
    weights (``use_ema``) or the raw training weights; normalization statistics come with them.
    Returned in eval mode.
    """
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {str(path)!r} does not exist")
    ckpt = torch.load(path, map_location=map_location, weights_only=False)
    if "upp_config" not in ckpt or "state_dict" not in ckpt:
        raise ValueError(f"{str(path)!r} is not a upp-train checkpoint (no 'upp_config' / 'state_dict')")
    cfg = OmegaConf.create(ckpt["upp_config"])
    trained = ckpt.get("upp_policy", {})
    backbone = OmegaConf.select(cfg, "model.encoder.backbone")
    if backbone is not None and "norm" in backbone and trained.get("backbone_norm"):
        # Rebuild the trunk with the normalization it was trained with, whether or not the
        # pretrained file that decided it ("auto") exists on this machine.
        backbone.norm = trained["backbone_norm"]
    policy = instantiate(cfg.model)
    prefix = "ema.module." if use_ema else "policy."
    state = {k[len(prefix) :]: v for k, v in ckpt["state_dict"].items() if k.startswith(prefix)}
    if not state:
        raise ValueError(
            f"{str(path)!r} has no weights under {prefix!r} (EMA disabled in training? use_ema=False)"
        )
    policy.load_state_dict(state)
    return policy.eval(), ckpt["upp_config"]
