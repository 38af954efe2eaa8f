"""The rollout callback inside a real (tiny) training run."""

from __future__ import annotations

from pathlib import Path

from tests.eval.rollout_checks import assert_rollout_logged
from tests.hydra_utils import compose_config
from upp.sim.config import EnvConfig
from upp.train import train


def test_rollout_callback_logs_success_and_video(tmp_path: Path):
    cfg = compose_config(
        "train",
        [
            "experiment=tiny",
            "trainer.enable_progress_bar=false",
            "trainer.max_steps=4",
            "logger=csv",
            "callbacks=rollout",
            "callbacks.rollout.n_envs=1",
            "callbacks.rollout.every_n_epochs=0",
            "rollout_suite.episodes_per_setting=1",
            "env.time_limit_s=1.0",
        ],
        output_dir=tmp_path,
    )
    metrics = train(cfg)
    # 1 s at 10 Hz (grouping: x2)
    assert_rollout_logged(metrics, tmp_path, "rollout", "rollouts", EnvConfig(time_limit_s=1.0))
