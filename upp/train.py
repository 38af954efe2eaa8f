"""``train(cfg)``: compose data, policy, trainer, loggers and callbacks from a Hydra config and fit.

The console entry ``upp-train`` (``upp.cli.train_main``) only adds ``@hydra.main``; tests call
:func:`train` on the real composed config, shrunk with overrides.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import lightning as L
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from upp.checkpoint import AtomicCheckpointIO
from upp.data.plan import Needs
from upp.lit import PolicyModule

log = logging.getLogger(__name__)


def instantiate_dict(cfg: DictConfig | None, what: str) -> list[Any]:
    """Instantiate every ``_target_`` entry of a name -> config mapping (loggers, callbacks)."""
    if cfg is None:
        return []
    if not isinstance(cfg, DictConfig):
        raise TypeError(f"{what} config must be a mapping of name -> config, got {type(cfg).__name__}")
    return [instantiate(c) for c in cfg.values() if isinstance(c, DictConfig) and "_target_" in c]


def run_config(cfg: DictConfig) -> dict[str, Any]:
    """The resolved run config without Hydra's own node (what checkpoints and loggers keep)."""
    job = OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])
    return OmegaConf.to_container(job, resolve=True)


def build_module(cfg: DictConfig, datamodule: L.LightningDataModule | None = None) -> PolicyModule:
    """Policy from ``cfg.model`` (normalized with the data's statistics) wrapped in a PolicyModule."""
    policy = instantiate(cfg.model)
    if datamodule is not None:
        if hasattr(datamodule, "require"):  # a dataset on disk: read what this policy needs
            datamodule.require(Needs.of_policy(policy))
        datamodule.setup("fit")
        policy.set_normalization(datamodule.stats)
    scheduler = cfg.optim.get("scheduler")
    return PolicyModule(
        policy,
        optimizer=instantiate(cfg.optim.optimizer),
        scheduler=instantiate(scheduler) if scheduler is not None else None,
        lr=cfg.optim.optimizer.lr,
        total_steps=scheduler.get("total_steps") if scheduler is not None else None,
        backbone_lr_scale=cfg.optim.backbone_lr_scale,
        ema=OmegaConf.to_container(cfg.optim.ema, resolve=True),
        seed=cfg.seed,
        config=run_config(cfg),
    )


def load_init_weights(module: PolicyModule, source: str) -> dict[str, Any]:
    """Fine-tuning: start ``module`` (its weights and EMA copy) from a trained policy's EMA weights.

    ``source`` is a ``upp-train`` checkpoint or a shipped policy's name (:mod:`upp.weights`). The
    normalization statistics come with the weights, replacing those fitted on this run's data:
    the network was trained on inputs normalized that way. Optimizer, schedule and step start
    afresh (for an exact resume of a run use ``ckpt_path``). The architecture must match: a
    mismatch is a ValueError naming the differing keys. Returns what was loaded (for the logs).
    """
    from upp.checkpoint import load_policy

    policy, source_cfg = load_policy(source)
    state = policy.state_dict()
    own = module.policy.state_dict()
    missing, unexpected = sorted(set(own) - set(state)), sorted(set(state) - set(own))
    shapes = sorted(k for k in set(own) & set(state) if own[k].shape != state[k].shape)
    if missing or unexpected or shapes:
        raise ValueError(
            f"init_weights={source!r} does not fit this run's model (another preset or width?): "
            f"missing {missing[:5]}, unexpected {unexpected[:5]}, other shapes {shapes[:5]}"
        )
    module.policy.load_state_dict(state)
    if module.ema is not None:
        module.ema.module.load_state_dict(state)
    log.info("initialised from %s (its EMA weights and normalization statistics)", source)
    return {"init_weights": str(source), "init_task": source_cfg.get("task_name")}


def train(cfg: DictConfig) -> dict[str, Any]:
    """Fit a policy as ``cfg`` says; returns the final metrics and the checkpoint paths."""
    if cfg.get("torch_threads"):
        torch.set_num_threads(int(cfg.torch_threads))
    L.seed_everything(cfg.seed, workers=True)
    datamodule = instantiate(cfg.data)
    module = build_module(cfg, datamodule)
    if cfg.get("init_weights") and not cfg.get("ckpt_path"):
        load_init_weights(module, str(cfg.init_weights))
    loggers = instantiate_dict(cfg.get("logger"), "logger")
    callbacks = instantiate_dict(cfg.get("callbacks"), "callbacks")
    trainer: L.Trainer = instantiate(
        cfg.trainer, logger=loggers or False, callbacks=callbacks, plugins=[AtomicCheckpointIO()]
    )
    hparams = {**run_config(cfg), "policy": module.policy.describe()}  # incl. which weights were used
    for logger in trainer.loggers:
        logger.log_hyperparams(hparams)
    log.info("training %s", type(module.policy).__name__)
    trainer.fit(module, datamodule=datamodule, ckpt_path=cfg.get("ckpt_path"))
    metrics: dict[str, Any] = {k: float(v) for k, v in trainer.callback_metrics.items()}
    ckpt = trainer.checkpoint_callback
    if ckpt is not None:
        metrics["best_checkpoint"] = ckpt.best_model_path or None
        metrics["last_checkpoint"] = save_final_checkpoint(trainer, Path(ckpt.dirpath or "."))
    metrics["global_step"] = trainer.global_step
    return metrics


def save_final_checkpoint(trainer: L.Trainer, dirpath: Path) -> str | None:
    """Write ``dirpath/last.ckpt`` with the weights the run ended with (EMA included).

    Checkpoint callbacks save at validation/epoch ends; a run that stops on ``max_steps`` in the
    middle of an epoch would otherwise leave a ``last.ckpt`` that is up to an epoch old. Returns the
    path, or None when checkpointing is off (``fast_dev_run``).
    """
    if trainer.fast_dev_run or trainer.global_step == 0:
        return None
    path = dirpath / "last.ckpt"
    # A full checkpoint (optimizer, loops, RNG: exact resume); atomic (AtomicCheckpointIO), rank 0 only.
    trainer.save_checkpoint(path, weights_only=False)
    return str(path)
