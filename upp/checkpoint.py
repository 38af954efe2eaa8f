"""Checkpoint files: atomic writes, weights-only reads, the policy rebuilt from an allow-listed config.

A crash mid-save never leaves a truncated ``.ckpt`` behind. Reading never runs code from the file:
checkpoints load with ``torch.load(weights_only=True)`` (tensors and plain Python types only; upp's
checkpoints hold nothing else) and the stored model config is instantiated only through
:func:`upp.safe_instantiate.safe_instantiate`.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import re
from collections.abc import Iterator
from typing import Any

import torch
from lightning.fabric.plugins import TorchCheckpointIO

from upp.fileio import atomic_path


def atomic_torch_save(obj: Any, path: str | os.PathLike) -> None:
    """``torch.save`` to a temporary file in the same folder, fsync, then rename over ``path``."""
    with atomic_path(path) as tmp:
        torch.save(obj, tmp)


@contextlib.contextmanager
def _weights_only_errors(path: Any) -> Iterator[None]:
    """Turn the weights-only loader's refusal into a ValueError that names the file."""
    try:
        yield
    except pickle.UnpicklingError as e:
        found = re.search(r"Unsupported global: GLOBAL (\S+)", str(e))
        detail = f"the loader refused the global {found.group(1)!r}" if found else str(e).splitlines()[0]
        raise ValueError(
            f"checkpoint {str(path)!r} was refused by the weights-only loader: it contains non-tensor "
            f"objects, which could run code when unpickled ({detail}); upp checkpoints hold only "
            "tensors and plain types"
        ) from None


def load_checkpoint_file(path: str | os.PathLike, map_location: Any = "cpu") -> dict[str, Any]:
    """``torch.load`` of ``path`` weights-only; a file with pickled objects is refused (ValueError)."""
    with _weights_only_errors(path):
        return torch.load(path, map_location=map_location, weights_only=True)


class AtomicCheckpointIO(TorchCheckpointIO):
    """Lightning checkpoint plugin: atomic saves (see :func:`atomic_torch_save`), weights-only loads
    (``upp-train ckpt_path=...`` resumes through it)."""

    def save_checkpoint(
        self, checkpoint: dict[str, Any], path: Any, storage_options: Any | None = None
    ) -> None:
        if storage_options is not None:
            raise TypeError(f"AtomicCheckpointIO takes no storage_options, got {storage_options!r}")
        atomic_torch_save(checkpoint, path)

    def load_checkpoint(
        self, path: Any, map_location: Any = None, weights_only: bool | None = None
    ) -> dict[str, Any]:
        if weights_only is False:
            raise ValueError(
                f"AtomicCheckpointIO loads weights-only; refusing weights_only=False for {str(path)!r}"
            )
        kwargs = {} if map_location is None else {"map_location": map_location}
        with _weights_only_errors(path):
            return super().load_checkpoint(path, weights_only=True, **kwargs)


def load_policy(
    path: str | os.PathLike, use_ema: bool = True, map_location: str | torch.device = "cpu"
) -> tuple[torch.nn.Module, dict[str, Any]]:
    """Rebuild the policy saved in a ``upp-train`` checkpoint: ``(policy, run_config)``.

    The policy is built from the run config stored in the checkpoint and loaded with the EMA
    weights (``use_ema``) or the raw training weights; normalization statistics come with them.
    Returned in eval mode. The file is read weights-only and its model config may build only upp's
    own modules (:mod:`upp.safe_instantiate`): a crafted checkpoint is refused with a ValueError.
    ``path`` may also name a shipped policy (:mod:`upp.weights`; an existing path wins).
    """
    from omegaconf import OmegaConf

    from upp.safe_instantiate import safe_instantiate
    from upp.weights import resolve_policy_path

    path = resolve_policy_path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {str(path)!r} does not exist")
    ckpt = load_checkpoint_file(path, map_location)
    if not isinstance(ckpt, dict) or "upp_config" not in ckpt or "state_dict" not in ckpt:
        raise ValueError(f"{str(path)!r} is not a upp-train checkpoint (no 'upp_config' / 'state_dict')")
    cfg = OmegaConf.create(ckpt["upp_config"])
    trained = ckpt.get("upp_policy", {})
    backbone = OmegaConf.select(cfg, "model.encoder.backbone")
    if backbone is not None and "norm" in backbone and trained.get("backbone_norm"):
        # Rebuild the trunk with the normalization it was trained with, whether or not the
        # pretrained file that decided it ("auto") exists on this machine.
        backbone.norm = trained["backbone_norm"]
    policy = safe_instantiate(cfg.model, f"checkpoint {str(path)!r}", "model")
    prefix = "ema.module." if use_ema else "policy."
    state = {k[len(prefix) :]: v for k, v in ckpt["state_dict"].items() if k.startswith(prefix)}
    if not state:
        why = (
            "a shipped checkpoint holds only the EMA weights: use_ema=True"
            if "upp_shipped" in ckpt
            else "EMA disabled in training? use_ema=False"
        )
        raise ValueError(f"{str(path)!r} has no weights under {prefix!r} ({why})")
    policy.load_state_dict(state)
    return policy.eval(), ckpt["upp_config"]
