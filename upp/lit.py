"""PolicyModule: the LightningModule that trains a :class:`upp.policy.Policy`.

It owns what is about training rather than about the policy: the optimizer with a lower
learning rate for the image backbone, warm-up + cosine LR schedule, an EMA copy of the weights
(checkpointed, and the one used for validation, rollouts and export), metric names, and the RNG
state needed for an exact resume: the torch / CUDA / numpy / python RNG states at the checkpoint are
restored when training starts again, so the flow times, noise and condition dropout of the next
steps are those of the uninterrupted run; the data order is restored by the training loader
(:class:`upp.data.sampler.ResumableDataLoader`), mid-epoch too. The EMA is updated right after each
optimizer step, so a checkpoint written at a batch's end holds the EMA of the weights it holds.
"""

from __future__ import annotations

import copy
import math
import random
from collections.abc import Callable
from typing import Any

import lightning as L
import numpy as np
import torch
from torch import nn

from upp import keys


def warmup_cosine(
    optimizer: torch.optim.Optimizer, total_steps: int, warmup_steps: int = 1000, min_lr_ratio: float = 0.0
) -> torch.optim.lr_scheduler.LambdaLR:
    """Linear warm-up over ``warmup_steps`` then cosine decay to ``min_lr_ratio`` x lr at ``total_steps``."""
    if total_steps <= 0:
        raise ValueError(f"total_steps must be positive, got {total_steps}")
    if warmup_steps < 0 or not 0.0 <= min_lr_ratio <= 1.0:
        raise ValueError(
            f"need warmup_steps >= 0 and 0 <= min_lr_ratio <= 1, got {warmup_steps}, {min_lr_ratio}"
        )

    def factor(step: int) -> float:
        if step < warmup_steps:
            return (step + 1) / warmup_steps
        progress = min(1.0, (step - warmup_steps) / max(1, total_steps - warmup_steps))
        return min_lr_ratio + (1.0 - min_lr_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))

    return torch.optim.lr_scheduler.LambdaLR(optimizer, factor)


def _numpy_state_to_plain(state: tuple) -> dict[str, Any]:
    name, keys_, pos, has_gauss, gauss = state
    return {
        "name": name,
        "keys": torch.from_numpy(keys_.astype(np.int64)),
        "pos": int(pos),
        "has_gauss": int(has_gauss),
        "gauss": float(gauss),
    }


def _numpy_state_from_plain(d: dict[str, Any]) -> tuple:
    return (d["name"], d["keys"].numpy().astype(np.uint32), d["pos"], d["has_gauss"], d["gauss"])


def _python_state_to_plain(state: tuple) -> dict[str, Any]:
    version, internal, gauss = state
    return {"version": version, "internal": torch.tensor(internal, dtype=torch.int64), "gauss": gauss}


def _python_state_from_plain(d: dict[str, Any]) -> tuple:
    return (d["version"], tuple(int(x) for x in d["internal"].tolist()), d["gauss"])


class EMA(nn.Module):
    """Exponential moving average of a module's parameters (buffers are copied).

    decay(step) = min(max_decay, (1 + step) / (10 + step)): early steps follow the weights closely.
    """

    def __init__(self, model: nn.Module, max_decay: float = 0.999) -> None:
        super().__init__()
        if not 0.0 <= max_decay < 1.0:
            raise ValueError(f"max_decay must be in [0, 1), got {max_decay}")
        self.module = copy.deepcopy(model).requires_grad_(False)
        self.module.eval()
        self.max_decay = max_decay
        self.register_buffer("num_updates", torch.zeros((), dtype=torch.int64))

    def decay(self) -> float:
        n = int(self.num_updates)
        return min(self.max_decay, (1.0 + n) / (10.0 + n))

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        d = self.decay()
        for ema_p, p in zip(self.module.parameters(), model.parameters(), strict=True):
            ema_p.lerp_(p.detach(), 1.0 - d)
        for ema_b, b in zip(self.module.buffers(), model.buffers(), strict=True):
            ema_b.copy_(b)
        self.num_updates += 1

    def train(self, mode: bool = True) -> EMA:
        # The averaged copy is only ever used for inference.
        super().train(mode)
        self.module.eval()
        return self


class PolicyModule(L.LightningModule):
    """Trains ``policy`` with ``policy.forward(batch) -> (loss, info)``.

    Args:
        policy: the :class:`upp.policy.Policy` (built by Hydra from ``conf/model``).
        optimizer: partial optimizer (``_partial_: true``), completed with the two param groups.
        scheduler: partial ``(optimizer, total_steps) -> LRScheduler`` or None.
        lr: the base learning rate (the optimizer is called with it; the backbone gets
            ``lr * backbone_lr_scale``).
        total_steps: the schedule's length; None or <= 0: what the trainer will run.
        backbone_lr_scale: learning-rate factor of the image backbone (paper: 0.1).
        ema: ``{"enabled": bool, "max_decay": float}``.
        seed: base seed for deterministic validation noise.
        config: the composed run config, saved in every checkpoint so that evaluation and export
            can rebuild the policy from the checkpoint alone (``upp.checkpoint.load_policy``).
    """

    def __init__(
        self,
        policy: nn.Module,
        optimizer: Callable[..., torch.optim.Optimizer],
        scheduler: Callable[..., Any] | None = None,
        *,
        lr: float,
        total_steps: int | None = None,
        backbone_lr_scale: float = 0.1,
        ema: dict[str, Any] | None = None,
        seed: int = 0,
        config: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        if backbone_lr_scale < 0:
            raise ValueError(f"backbone_lr_scale must be >= 0, got {backbone_lr_scale}")
        if not (isinstance(lr, int | float) and math.isfinite(lr) and lr > 0):
            raise ValueError(f"optim.optimizer.lr must be a positive number, got {lr!r}")
        self.lr = float(lr)
        self.total_steps = None if total_steps is None or int(total_steps) <= 0 else int(total_steps)
        self.policy = policy
        self.optimizer_factory = optimizer
        self.scheduler_factory = scheduler
        self.backbone_lr_scale = backbone_lr_scale
        ema = dict(ema or {})
        self.ema = EMA(policy, float(ema.get("max_decay", 0.999))) if ema.get("enabled", True) else None
        self.seed = seed
        self.config = config
        self._restored_rng: dict[str, Any] | None = None

    @property
    def eval_policy(self) -> nn.Module:
        """The weights used for evaluation: the EMA copy when enabled."""
        return self.ema.module if self.ema is not None else self.policy

    # ------------------------------------------------------------------ steps
    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        loss, info = self.policy(batch)
        self._require_finite("train/loss", loss, batch_idx)
        bs = batch[keys.ACTION].shape[0]
        self.log("train/loss", loss, prog_bar=True, batch_size=bs)
        for name, value in info.items():
            self.log(f"train/{name}", value, batch_size=bs)
        return loss

    def optimizer_step(self, *args: Any, **kwargs: Any) -> None:
        super().optimizer_step(*args, **kwargs)
        # Right after the weights change, before any ``on_train_batch_end`` callback: a checkpoint
        # written there (``every_n_train_steps``) holds the EMA of the weights it holds.
        if self.ema is not None:
            self.ema.update(self.policy)

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        # Fixed noise and flow times per batch: val/loss is comparable across epochs and does not
        # consume the training RNG (which keeps resumed runs identical to uninterrupted ones).
        devices = [self.device] if self.device.type == "cuda" else []
        with torch.random.fork_rng(devices=devices):
            torch.manual_seed(self.seed + 7919 * batch_idx)
            loss, _ = self.eval_policy(batch)
        self._require_finite("val/loss", loss, batch_idx)
        self.log("val/loss", loss, prog_bar=True, batch_size=batch[keys.ACTION].shape[0], sync_dist=True)
        return loss

    def _require_finite(self, metric: str, loss: torch.Tensor, batch_idx: int) -> None:
        """Stop the run on a NaN or inf loss, before it is logged, stepped on or checkpointed: raised
        here, it propagates out of ``trainer.fit`` before any checkpoint callback sees the value (a
        NaN would otherwise be kept as the "best" val/loss) or ``upp.train`` saves ``last.ckpt``."""
        if bool(torch.isfinite(loss.detach()).all()):  # one device sync per step
            return
        raise FloatingPointError(
            f"{metric} is {loss.detach().float().cpu().tolist()} at global step {self.global_step} "
            f"(epoch {self.current_epoch}, batch {batch_idx}); expected a finite loss. The run stops "
            "here, before an optimizer step or a checkpoint uses it: check the data "
            "(upp-data check PATH), the learning rate and the precision"
        )

    # ------------------------------------------------------------ optimizers
    def configure_optimizers(self) -> dict[str, Any]:
        groups = self.policy.param_groups()
        base_lr = self.lr
        param_groups = [{"params": [p for p in groups["rest"] if p.requires_grad], "name": "rest"}]
        backbone = [p for p in groups.get("backbone", []) if p.requires_grad]
        if backbone:
            param_groups.append(
                {"params": backbone, "lr": base_lr * self.backbone_lr_scale, "name": "backbone"}
            )
        optimizer = self.optimizer_factory(params=param_groups, lr=base_lr)
        if self.scheduler_factory is None:
            return {"optimizer": optimizer}
        # The schedule's length comes from the config when it gives one (so a run resumed with a
        # different stopping point keeps its schedule), else from what the trainer will run.
        total = self.total_steps or max(1, int(self.trainer.estimated_stepping_batches))
        scheduler = self.scheduler_factory(optimizer=optimizer, total_steps=int(total))
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}

    # ------------------------------------------------------------ checkpoints
    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        if self.config is not None:
            checkpoint["upp_config"] = self.config
        checkpoint["upp_policy"] = self.policy.describe()
        checkpoint["upp_rng"] = {
            "torch": torch.get_rng_state(),
            "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
            # Plain types and tensors only, so the checkpoint loads with torch.load(weights_only=True).
            "numpy": _numpy_state_to_plain(np.random.get_state()),
            "python": _python_state_to_plain(random.getstate()),
        }

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        self._restored_rng = checkpoint.get("upp_rng")

    def on_train_start(self) -> None:
        # Restored here, after Lightning's own set-up and sanity check have run.
        if self._restored_rng is None:
            return
        rng, self._restored_rng = self._restored_rng, None
        torch.set_rng_state(rng["torch"])
        if rng["cuda"] and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(rng["cuda"])
        np.random.set_state(_numpy_state_from_plain(rng["numpy"]))
        random.setstate(_python_state_from_plain(rng["python"]))
