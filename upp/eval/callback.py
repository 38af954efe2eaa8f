"""Lightning callback: roll the (EMA) policy out in PushEnv (or the arm env) during and after training."""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import lightning as L
import torch
from omegaconf import DictConfig, OmegaConf

from upp.eval.run import rollout_suite, suite_episodes
from upp.runtime.loading import LoadedPolicy

log = logging.getLogger(__name__)


class RolloutCallback(L.Callback):
    """Every ``every_n_epochs`` epochs (and at the end of training) run ``suite`` with the weights
    used for evaluation (EMA when enabled) and log ``<prefix>/<row>/success_rate``, the continuous
    errors and mean episode length, plus one video per suite row (to wandb when it is a logger;
    always kept on disk under ``<run>/rollouts/step_<N>/``, ``<run>/<prefix>/step_<N>/`` for
    another prefix).

    Args:
        env: ``upp.sim.config.EnvConfig`` (its image size is set to the policy's); the env it
            names runs (``upp.sim.make_env``): an ``upp.arm.config.ArmEnvConfig`` rolls out on the
            simulated OM-Y (``conf/callbacks/rollout_omy.yaml``).
        suite: a ``conf/eval/suite`` mapping (name, episodes_per_setting, settings).
        every_n_epochs: period in epochs; 0 = only at the end.
        at_end: also run when training ends.
        n_envs: environment processes.
        prompt_kind: ``human`` or ``vlm``.
        videos_per_setting: recorded episodes per suite row.
        image_hw: the policy's camera size (H, W); defaults to the policy's ``image_shape``.
        prefix: the metrics' namespace (``rollout``; ``rollout_omy`` for the arm).
    """

    def __init__(
        self,
        env: Any,
        suite: Mapping[str, Any],
        every_n_epochs: int = 10,
        at_end: bool = True,
        n_envs: int = 2,
        prompt_kind: str = "human",
        videos_per_setting: int = 1,
        image_hw: tuple[int, int] | None = None,
        prefix: str = "rollout",
    ) -> None:
        super().__init__()
        if every_n_epochs < 0:
            raise ValueError(f"every_n_epochs must be >= 0, got {every_n_epochs}")
        if not isinstance(prefix, str) or not prefix or "/" in prefix:
            raise ValueError(f"prefix must be a non-empty name without '/', got {prefix!r}")
        self.prefix = prefix
        self.env = env
        self.suite = (
            OmegaConf.to_container(suite, resolve=True) if isinstance(suite, DictConfig) else dict(suite)
        )
        self.every_n_epochs, self.at_end = every_n_epochs, at_end
        self.n_envs, self.prompt_kind, self.videos_per_setting = n_envs, prompt_kind, videos_per_setting
        self.image_hw = tuple(image_hw) if image_hw is not None else None
        self._last_step: int | None = None

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        epoch = trainer.current_epoch + 1
        if self.every_n_epochs and epoch % self.every_n_epochs == 0:
            self.run(trainer, pl_module)

    def on_train_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self.at_end and self._last_step != trainer.global_step:
            self.run(trainer, pl_module)

    @torch.no_grad()
    def run(self, trainer: L.Trainer, pl_module: L.LightningModule) -> dict[str, float]:
        """Roll out now; returns the logged metrics."""
        if trainer.sanity_checking or not trainer.is_global_zero:
            return {}
        import dataclasses

        policy = pl_module.eval_policy
        was_training, threads = policy.training, torch.get_num_threads()
        policy.eval()
        if pl_module.device.type == "cpu":
            torch.set_num_threads(1)  # the env workers need the other cores (see conf/eval.yaml)
        try:
            hw = self.image_hw or policy.image_shape
            if hw is None:
                raise ValueError("RolloutCallback needs image_hw: the policy does not record its image_shape")
            loaded = LoadedPolicy.from_policy(policy, tuple(hw), describe={})
            env_config = dataclasses.replace(self.env, image_height_px=int(hw[0]), image_width_px=int(hw[1]))
            episodes = suite_episodes(self.suite, self.prompt_kind, self.videos_per_setting)
            folder = "rollouts" if self.prefix == "rollout" else self.prefix
            video_dir = Path(trainer.default_root_dir) / folder / f"step_{trainer.global_step:07d}"
            summary, records = rollout_suite(
                loaded,
                env_config,
                episodes,
                self.n_envs,
                str(pl_module.device),
                video_dir,
                progress=False,
                noise_seed=0,  # the same noise per episode at every step: rollouts compare across steps
            )
        finally:
            policy.train(was_training)
            torch.set_num_threads(threads)
        metrics: dict[str, float] = {}
        p = self.prefix
        for row, s in summary.items():
            metrics[f"{p}/{row}/success_rate"] = s["success_rate"]
            metrics[f"{p}/{row}/mean_length"] = s["mean_length"]
            for k, v in s["mean_errors"].items():
                metrics[f"{p}/{row}/{k}"] = v
        metrics[f"{p}/success_rate"] = sum(s["successes"] for s in summary.values()) / max(
            1, sum(s["episodes"] for s in summary.values())
        )
        for logger in trainer.loggers:
            logger.log_metrics(metrics, step=trainer.global_step)
        trainer.callback_metrics.update({k: torch.tensor(v) for k, v in metrics.items()})
        self._log_videos(trainer, records, p)
        self._last_step = trainer.global_step
        log.info(
            "%s at step %d: %s",
            p,
            trainer.global_step,
            {k: round(v, 3) for k, v in metrics.items() if k.endswith("success_rate")},
        )
        return metrics

    @staticmethod
    def _log_videos(trainer: L.Trainer, records: list[dict[str, Any]], prefix: str) -> None:
        from lightning.pytorch.loggers import WandbLogger

        videos = {r["group"] or r["task"]: r["video"] for r in records if r.get("video")}
        for logger in trainer.loggers:
            if isinstance(logger, WandbLogger):
                for row, path in videos.items():
                    logger.log_video(
                        f"{prefix}/{row}/video", [path], step=trainer.global_step, format=["mp4"]
                    )
