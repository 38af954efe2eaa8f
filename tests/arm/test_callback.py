"""The OM-Y rollout callback (callbacks=rollout_omy) inside a real (tiny) training run."""

from __future__ import annotations

from pathlib import Path

from tests.eval.rollout_checks import assert_rollout_logged
from tests.hydra_utils import compose_config
from upp.arm.config import ArmEnvConfig
from upp.train import train


def test_omy_rollout_callback_logs_per_task_metrics_and_videos(tmp_path: Path):
    cfg = compose_config(
        "train",
        [
            "experiment=tiny",
            "trainer.enable_progress_bar=false",
            "trainer.max_steps=2",
            "logger=csv",
            "callbacks=rollout_omy",
            "callbacks.rollout_omy.n_envs=1",
            "callbacks.rollout_omy.every_n_epochs=0",
            "callbacks.rollout_omy.env.time_limit_s=0.5",
            "rollout_suite.episodes_per_setting=1",
        ],
        output_dir=tmp_path,
    )
    metrics = train(cfg)
    assert_rollout_logged(metrics, tmp_path, "rollout_omy", "rollout_omy", ArmEnvConfig(time_limit_s=0.5))
    assert not any(k.startswith("rollout/") for k in metrics)  # the PushEnv callback is not selected
