"""Periodic progress lines for batch jobs (no terminal, progress bar off, Hydra log files)."""

from __future__ import annotations

import logging
import time
from typing import Any

import lightning as L

log = logging.getLogger("upp.progress")


class ProgressLog(L.Callback):
    """Every ``every_n_steps`` optimizer steps log step / max_steps, the latest train loss,
    samples per second and an ETA; after each validation, the validation loss."""

    def __init__(self, every_n_steps: int = 100) -> None:
        if every_n_steps <= 0:
            raise ValueError(f"every_n_steps must be positive, got {every_n_steps}")
        self.every_n_steps = every_n_steps
        self._t0 = 0.0
        self._samples = 0
        self._start_step = 0

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._t0, self._samples, self._start_step = time.monotonic(), 0, trainer.global_step

    def on_train_batch_end(
        self, trainer: L.Trainer, pl_module: L.LightningModule, outputs: Any, batch: Any, batch_idx: int
    ) -> None:
        from upp import keys

        self._samples += int(batch[keys.ACTION].shape[0])
        step = trainer.global_step
        if step % self.every_n_steps or not trainer.is_global_zero:
            return
        elapsed = time.monotonic() - self._t0
        done = step - self._start_step
        total = trainer.max_steps if trainer.max_steps and trainer.max_steps > 0 else None
        eta = f", eta {(total - step) * elapsed / max(done, 1) / 60:.1f} min" if total else ""
        loss = trainer.callback_metrics.get("train/loss")
        loss_s = f"{float(loss):.4f}" if loss is not None else "n/a"
        log.info(
            "step %d%s  train/loss %s  %.0f samples/s%s",
            step,
            f"/{total}" if total else "",
            loss_s,
            self._samples / max(elapsed, 1e-9),
            eta,
        )

    def on_validation_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        val = trainer.callback_metrics.get("val/loss")
        if val is not None and not trainer.sanity_checking and trainer.is_global_zero:
            log.info("step %d  val/loss %.4f", trainer.global_step, float(val))
